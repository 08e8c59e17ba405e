# A campaign of `fakeserver experiment` across pods: a Kubernetes Job in indexed completion
# mode. Pod K (its completion index, 0-based) runs shard K+1 of SHARDS; the daemon and the
# expert run in the same container and talk over the pod's loopback; every shard writes its
# folder on a shared volume, and `fakeserver experiment merge` joins them (docs/experiments.md).
#
# Bring your own image: this project's package plus your expert, e.g.
#   FROM rcss-fakeserver:full       (docker build --target full -f docker/Dockerfile)
#   COPY --chown=fakeserver my-agent/ /agent/
# and a ReadWriteMany volume (claim `fakeserver-campaign`) holding the case base.
#
#   kubectl apply -f docker/experiment-job.yaml
#   kubectl wait --for=condition=complete job/fakeserver-connecting --timeout=24h
#   # then, in any pod with the volume mounted:
#   fakeserver experiment merge /campaign/shard-* -o /campaign/merged
#
# A pod that fails is started again (backoffLimitPerIndex) and goes on with --resume: what its
# shard had answered already is not presented again.
apiVersion: batch/v1
kind: Job
metadata:
  name: fakeserver-connecting
spec:
  completionMode: Indexed
  completions: 8          # = SHARDS below
  parallelism: 8
  backoffLimitPerIndex: 3
  maxFailedIndexes: 8
  template:
    spec:
      restartPolicy: Never
      securityContext:
        runAsUser: 10001
        runAsNonRoot: true
      containers:
        - name: experiment
          image: my-team-fakeserver:latest      # your image: the package and your expert
          workingDir: /campaign
          env:
            - name: SHARDS
              value: "8"
            - name: EXPERT
              value: "/agent/start_player -h {host} -p {port} -t {team}"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec fakeserver experiment connecting
              --case-base /campaign/casebase.jsonl
              --expert "$EXPERT" --players 11 --clock synch
              --runs 25 --per-run 100 --seed 0
              --shard "$((JOB_COMPLETION_INDEX + 1))/$SHARDS" --resume
              -o "/campaign/shard-$((JOB_COMPLETION_INDEX + 1))"
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
          volumeMounts:
            - name: campaign
              mountPath: /campaign
      volumes:
        - name: campaign
          persistentVolumeClaim:
            claimName: fakeserver-campaign
