/* A benchmark agent in C: N players on loopback UDP that do nothing but answer, so that
 * the daemon, not the agent, is what bench/daemon.py measures.
 *
 *   agent PORT N synch|synch-poll|realtime|realtime-poll SECONDS
 *
 * Each player sends (init TEAM (version 19)) to PORT, talks to the port the reply came
 * from, and sends (change_view narrow). In synch mode it answers every (think) with
 * (dash 50) and (done) at once (synch-poll: polling its sockets in a busy loop instead of
 * sleeping in epoll_wait, so that no wake-up of a sleeping CPU lies between a (think) and
 * its answer) and stamps every (think) with CLOCK_MONOTONIC (the cycles, however the server
 * counts them); in realtime mode it stamps every sense_body and answers it with (dash 50); realtime-poll does the same but, from 3 ms before each sense_body is
 * due (on the 100 ms grid of the first), polls its sockets in a busy loop instead of sleeping in
 * epoll_wait, so that the stamps do not include the time a sleeping (virtual) CPU takes to
 * wake up. It prints "ready" once all are connected, runs SECONDS, and prints one
 * JSON line: {"thinks": T, "stamps": [[seconds, ...] per player]}.
 *
 * Loopback only; the run is bounded by SECONDS and each player by 100000 stamps.
 */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

#define MAX_PLAYERS 22
#define MAX_STAMPS 100000

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void die(const char *what) {
    perror(what);
    exit(1);
}

int main(int argc, char **argv) {
    if (argc != 5) {
        fprintf(stderr, "usage: agent PORT N synch|synch-poll|realtime|realtime-poll SECONDS\n");
        return 2;
    }
    int port = atoi(argv[1]);
    int n = atoi(argv[2]);
    int synch = strcmp(argv[3], "synch") == 0 || strcmp(argv[3], "synch-poll") == 0;
    int synch_poll = strcmp(argv[3], "synch-poll") == 0;
    int poll_mode = strcmp(argv[3], "realtime-poll") == 0;
    double seconds = atof(argv[4]);
    if (n < 1 || n > MAX_PLAYERS) {
        fprintf(stderr, "N must be 1..%d\n", MAX_PLAYERS);
        return 2;
    }
    int socks[MAX_PLAYERS];
    static double stamps[MAX_PLAYERS][MAX_STAMPS];
    int counts[MAX_PLAYERS] = {0};
    char buf[65536];
    int ep = epoll_create1(0);
    if (ep < 0) die("epoll_create1");
    for (int i = 0; i < n; i++) {
        int s = socket(AF_INET, SOCK_DGRAM, 0);
        if (s < 0) die("socket");
        struct sockaddr_in me = {.sin_family = AF_INET, .sin_port = 0};
        me.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        if (bind(s, (struct sockaddr *)&me, sizeof me) < 0) die("bind");
        struct sockaddr_in srv = {.sin_family = AF_INET, .sin_port = htons(port)};
        srv.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        char init[64];
        int len = snprintf(init, sizeof init, "(init %s (version 19))", i < 11 ? "A" : "B");
        if (sendto(s, init, len + 1, 0, (struct sockaddr *)&srv, sizeof srv) < 0) die("sendto");
        struct timeval tv = {.tv_sec = 5, .tv_usec = 0};
        setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
        struct sockaddr_in from;
        socklen_t flen = sizeof from;
        if (recvfrom(s, buf, sizeof buf, 0, (struct sockaddr *)&from, &flen) < 0) die("init reply");
        if (connect(s, (struct sockaddr *)&from, flen) < 0) die("connect");
        send(s, "(change_view narrow)", 21, 0);
        struct epoll_event ev = {.events = EPOLLIN, .data.u32 = (unsigned)i};
        if (epoll_ctl(ep, EPOLL_CTL_ADD, s, &ev) < 0) die("epoll_ctl");
        socks[i] = s;
    }
    printf("ready\n");
    fflush(stdout);
    long thinks = 0;
    double end = now() + seconds;
    struct epoll_event events[MAX_PLAYERS];
    while (synch_poll && now() < end) {
        for (int i = 0; i < n; i++) {
            ssize_t got = recv(socks[i], buf, sizeof buf, MSG_DONTWAIT);
            if (got >= 7 && memcmp(buf, "(think)", 7) == 0) {
                thinks++;
                if (counts[i] < MAX_STAMPS) stamps[i][counts[i]++] = now();
                send(socks[i], "(dash 50)", 10, 0);
                send(socks[i], "(done)", 7, 0);
            }
        }
    }
    double due = 0, anchor = 0; /* the next sense_body of player 0 is due on a 100 ms grid */
    while (poll_mode && now() < end) {
        double t = now();
        int all_in = 1; /* every player has this cycle's sense_body: nothing to wait for */
        for (int i = 1; i < n; i++)
            if (counts[i] < counts[0]) all_in = 0;
        if (due > 0 && t < due - 0.003 && (all_in || t > due - 0.08)) {
            double until = due - 0.003;
            struct timespec ts = {.tv_sec = (time_t)until};
            ts.tv_nsec = (long)((until - (double)ts.tv_sec) * 1e9);
            clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL);
        }
        for (int i = 0; i < n; i++) {
            for (;;) {
                ssize_t got = recv(socks[i], buf, sizeof buf, MSG_DONTWAIT);
                if (got < 0) break;
                if (got >= 11 && memcmp(buf, "(sense_body", 11) == 0 && counts[i] < MAX_STAMPS) {
                    double at = now();
                    stamps[i][counts[i]++] = at;
                    send(socks[i], "(dash 50)", 10, 0);
                    if (i == 0) {
                        if (anchor == 0) anchor = at;
                        /* the grid of the first stamp: a late stamp does not move it */
                        double m = (double)(long)((at - anchor) / 0.1 + 0.5);
                        due = anchor + (m + 1) * 0.1;
                    }
                }
            }
        }
    }
    while (!poll_mode && !synch_poll && now() < end) {
        int k = epoll_wait(ep, events, MAX_PLAYERS, 200);
        if (k < 0 && errno != EINTR) die("epoll_wait");
        for (int e = 0; e < k; e++) {
            int i = (int)events[e].data.u32;
            for (;;) {
                ssize_t got = recv(socks[i], buf, sizeof buf, MSG_DONTWAIT);
                if (got < 0) break; /* EAGAIN: drained; ECONNREFUSED: the server went */
                if (synch) {
                    if (got >= 7 && memcmp(buf, "(think)", 7) == 0) {
                        thinks++;
                        if (counts[i] < MAX_STAMPS) stamps[i][counts[i]++] = now();
                        send(socks[i], "(dash 50)", 10, 0);
                        send(socks[i], "(done)", 7, 0);
                    }
                } else if (got >= 11 && memcmp(buf, "(sense_body", 11) == 0) {
                    if (counts[i] < MAX_STAMPS) stamps[i][counts[i]++] = now();
                    send(socks[i], "(dash 50)", 10, 0); /* an answer a cycle, as agents give */
                }
            }
        }
    }
    printf("{\"thinks\": %ld, \"stamps\": [", thinks);
    for (int i = 0; i < n; i++) {
        printf(i ? ", [" : "[");
        for (int j = 0; j < counts[i]; j++) printf(j ? ", %.9f" : "%.9f", stamps[i][j]);
        printf("]");
    }
    printf("]}\n");
    fflush(stdout);
    return 0;
}
