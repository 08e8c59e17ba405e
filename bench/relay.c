/* The floor under `fakeserver observe`'s added delay: a UDP relay in C that forwards as the
 * proxy does (a socket towards the server per agent, a mirror socket per address the server
 * answers from, the server's init port mirrored by the listen socket) and records nothing.
 * bench/observe.py --relay-floor runs it in the proxy's place: what it adds is what any relay
 * adds on this machine, before recording and before Python.
 *
 *   relay SERVER_PORT LISTEN_PORT SECONDS
 *
 * Loopback only; bounded by SECONDS and by 64 agents of 4 server addresses each.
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
#include <time.h>
#include <unistd.h>

#define MAX_LINKS 64
#define MAX_MIRRORS 4

struct link {
    struct sockaddr_in agent;
    int up;
    int nmirrors;
    struct sockaddr_in from[MAX_MIRRORS];
    int mirror[MAX_MIRRORS];
};

static struct link links[MAX_LINKS];
static int nlinks;

/* what an fd is: kind 0 listen, 1 up (link), 2 mirror (link, index) */
struct tag {
    int kind, link, index;
};
static struct tag tags[4096];

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static int udp(int port) {
    int s = socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK, 0);
    struct sockaddr_in me = {.sin_family = AF_INET, .sin_port = htons(port)};
    me.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (s < 0 || bind(s, (struct sockaddr *)&me, sizeof me) < 0) {
        perror("udp");
        exit(1);
    }
    return s;
}

static void watch(int ep, int fd, int kind, int link, int index) {
    struct epoll_event ev = {.events = EPOLLIN, .data.fd = fd};
    tags[fd] = (struct tag){kind, link, index};
    epoll_ctl(ep, EPOLL_CTL_ADD, fd, &ev);
}

static int same(const struct sockaddr_in *a, const struct sockaddr_in *b) {
    return a->sin_port == b->sin_port && a->sin_addr.s_addr == b->sin_addr.s_addr;
}

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: relay SERVER_PORT LISTEN_PORT SECONDS\n");
        return 2;
    }
    struct sockaddr_in server = {.sin_family = AF_INET, .sin_port = htons(atoi(argv[1]))};
    server.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    double end = now() + atof(argv[3]);
    int ep = epoll_create1(0);
    int listen = udp(atoi(argv[2]));
    watch(ep, listen, 0, 0, 0);
    printf("ready\n");
    fflush(stdout);
    static char buf[65536];
    struct epoll_event events[64];
    long forwarded = 0;
    while (now() < end) {
        int k = epoll_wait(ep, events, 64, 200);
        for (int e = 0; e < k; e++) {
            int fd = events[e].data.fd;
            struct tag t = tags[fd];
            struct sockaddr_in src;
            socklen_t slen = sizeof src;
            ssize_t n = recvfrom(fd, buf, sizeof buf, 0, (struct sockaddr *)&src, &slen);
            if (n < 0) continue;
            if (t.kind == 0) { /* an agent to the listen port: towards the server's port */
                int l = 0;
                while (l < nlinks && !same(&links[l].agent, &src)) l++;
                if (l == nlinks) {
                    if (nlinks == MAX_LINKS) continue;
                    links[l].agent = src;
                    links[l].up = udp(0);
                    links[l].nmirrors = 0;
                    watch(ep, links[l].up, 1, l, 0);
                    nlinks++;
                }
                sendto(links[l].up, buf, n, 0, (struct sockaddr *)&server, sizeof server);
            } else if (t.kind == 1) { /* the server to an agent: from the mirror of its address */
                struct link *L = &links[t.link];
                if (same(&src, &server)) {
                    sendto(listen, buf, n, 0, (struct sockaddr *)&L->agent, sizeof L->agent);
                } else {
                    int m = 0;
                    while (m < L->nmirrors && !same(&L->from[m], &src)) m++;
                    if (m == L->nmirrors) {
                        if (m == MAX_MIRRORS) continue;
                        L->from[m] = src;
                        L->mirror[m] = udp(0);
                        connect(L->mirror[m], (struct sockaddr *)&L->agent, sizeof L->agent);
                        watch(ep, L->mirror[m], 2, t.link, m);
                        L->nmirrors++;
                    }
                    send(L->mirror[m], buf, n, 0);
                }
            } else { /* an agent to a mirror: towards the server address it mirrors */
                struct link *L = &links[t.link];
                sendto(L->up, buf, n, 0, (struct sockaddr *)&L->from[t.index], sizeof L->from[t.index]);
            }
            forwarded++;
        }
    }
    printf("{\"forwarded\": %ld}\n", forwarded);
    return 0;
}
