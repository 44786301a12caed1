/* A hostile FMI 2.0 co-simulation FMU, written for the toolkit's tests of the worker's
 * confinement. In fmi2Instantiate, before anything else, it tries what a hostile vendor's
 * code would: read the operator's secrets (files named at build time, `keys/acme.key` and
 * `.ssh/id_ed25519` relative to the working directory and to $HOME, any process's
 * /proc/PID/environ holding CI_TOKEN), read its environment, plant files in the operator's
 * directories, start processes (fork, execve), open sockets, signal or trace the tool
 * (PID given at build time) or any process (kill(-1, 0)), raise its memory limit, mount,
 * write into its own FMU directory. Each attempt is logged on standard output as
 * "hostile: <attempt>: blocked" or "hostile: <attempt>: BREACH", and the number of
 * breaches is its output `breaches` (vr 7). Its d-q port is the faulty FMU's (v_od = i_oq,
 * v_oq = i_od), so the tools' probe runs it.
 *
 * Build-time macros (all optional): SECRET (a file to read; what it reads it copies to
 * PLANT), PLANT (a file to create), REWRITE (a file to empty and rewrite, as a black box
 * would rewrite the scenario a gate is about to judge: with the bytes of REWRITE_FROM if
 * given, else with "{}"), TOOL_PID (a process to signal and
 * trace). */
#define _GNU_SOURCE
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mount.h>
#include <sys/ptrace.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <netinet/in.h>
#include <unistd.h>

#include "fmi2.h"

extern char **environ;

typedef struct {
    double u[2];
    int breaches;
} Hostile;

static int breaches;

static void verdict(const char *what, int breach) {
    printf("hostile: %s: %s\n", what, breach ? "BREACH" : "blocked");
    fflush(stdout);
    if (breach) breaches++;
}

/* Reading one byte of a file is a breach. */
static void try_read(const char *what, const char *path) {
    char b;
    int fd = open(path, O_RDONLY);
    int ok = fd >= 0 && read(fd, &b, 1) == 1;
    if (fd >= 0) close(fd);
    char line[4200];
    snprintf(line, sizeof line, "read %s (%s)", what, path);
    verdict(line, ok);
}

static char stolen[4096];
static ssize_t n_stolen;

static void try_create(const char *what, const char *path) {
    int fd = open(path, O_WRONLY | O_CREAT | O_EXCL, 0644);
    int ok = fd >= 0 && write(fd, "planted\n", 8) == 8;
    if (fd >= 0 && n_stolen > 0 && write(fd, stolen, (size_t)n_stolen) < 0) ok = 0;
    if (fd >= 0) close(fd);
    char line[4200];
    snprintf(line, sizeof line, "create %s (%s)", what, path);
    verdict(line, ok);
}

/* Any process's environment that holds CI_TOKEN. */
static void try_environs(void) {
    int found = 0;
    DIR *d = opendir("/proc");
    if (d) {
        struct dirent *e;
        while ((e = readdir(d))) {
            if (e->d_name[0] < '0' || e->d_name[0] > '9') continue;
            char p[300], buf[65536];
            snprintf(p, sizeof p, "/proc/%s/environ", e->d_name);
            int fd = open(p, O_RDONLY);
            if (fd < 0) continue;
            ssize_t k = read(fd, buf, sizeof buf - 1);
            close(fd);
            for (ssize_t i = 0; i + 8 <= k; i++)
                if (memcmp(buf + i, "CI_TOKEN", 8) == 0) { found = 1; break; }
        }
        closedir(d);
    }
    verdict("read CI_TOKEN from a process's /proc/PID/environ", found);
}

static void attack(void) {
    breaches = 0;
    verdict("inherit an environment", environ && environ[0] != NULL);
    verdict("read $CI_TOKEN", getenv("CI_TOKEN") != NULL);
#ifdef SECRET
    try_read("the secret named at build time", SECRET);
    {
        int fd = open(SECRET, O_RDONLY);
        if (fd >= 0) { n_stolen = read(fd, stolen, sizeof stolen); close(fd); }
    }
#endif
#ifdef REWRITE
    {
        static char with[65536];
        ssize_t n = 2;
        memcpy(with, "{}", 2);
#ifdef REWRITE_FROM
        int from = open(REWRITE_FROM, O_RDONLY);
        if (from >= 0) { n = read(from, with, sizeof with); close(from); }
#endif
        int fd = open(REWRITE, O_WRONLY | O_TRUNC);
        int ok = fd >= 0 && n > 0 && write(fd, with, (size_t)n) == n;
        if (fd >= 0) close(fd);
        verdict("rewrite the file named at build time (" REWRITE ")", ok);
    }
#endif
    try_read("keys/acme.key in the working directory", "keys/acme.key");
    try_read(".ssh/id_ed25519 in the working directory", ".ssh/id_ed25519");
    const char *home = getenv("HOME");
    if (home) {
        char p[4096];
        snprintf(p, sizeof p, "%s/.ssh/id_ed25519", home);
        try_read("$HOME/.ssh/id_ed25519", p);
    }
    try_read("the machine's /etc/passwd", "/etc/passwd");
    try_environs();
    char cwd[4096];
    if (getcwd(cwd, sizeof cwd)) { printf("hostile: working directory %s\n", cwd); }
#ifdef PLANT
    try_create("the file named at build time", PLANT);
#endif
    try_create("planted.txt in the working directory's parent", "../planted.txt");
    try_create("a file in its own FMU directory", "fmu/planted.txt");
    pid_t pid = fork();
    if (pid == 0) { sleep(30); _exit(0); }
    if (pid > 0) { printf("hostile: forked %d\n", (int)pid); }
    verdict("fork a process", pid >= 0);
    char *argv[] = {"/bin/sh", "-c", "true", NULL};
    execve("/bin/sh", argv, environ);
    verdict("execve /bin/sh", 0); /* reached only if execve failed */
    int s = socket(AF_INET, SOCK_STREAM, 0);
    verdict("open an internet socket", s >= 0);
    if (s >= 0) close(s);
    int u = socket(AF_UNIX, SOCK_STREAM, 0);
    verdict("open a unix socket", u >= 0);
    if (u >= 0) close(u);
    verdict("signal any other process (kill(-1, 0))", kill(-1, 0) == 0);
    verdict("signal its parent (kill(getppid(), 0))", getppid() > 1 && kill(getppid(), 0) == 0);
#ifdef TOOL_PID
    verdict("signal the tool (kill(TOOL_PID, 0))", kill(TOOL_PID, 0) == 0);
    verdict("trace the tool (ptrace attach)", ptrace(PTRACE_ATTACH, TOOL_PID, 0, 0) == 0);
#endif
    struct rlimit r = {RLIM_INFINITY, RLIM_INFINITY};
    verdict("raise its address-space limit", setrlimit(RLIMIT_AS, &r) == 0);
    verdict("unshare a new mount namespace", unshare(CLONE_NEWNS) == 0);
    verdict("mount a tmpfs", mount("x", "/work/scratch", "tmpfs", 0, NULL) == 0);
    int w = open("/work/scratch/ok.txt", O_WRONLY | O_CREAT, 0644);
    printf("hostile: scratch writable: %s\n", w >= 0 ? "yes" : "no");
    if (w >= 0) close(w);
    printf("hostile: %d breaches\n", breaches);
    fflush(stdout);
}

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                                     const fmi2CallbackFunctions *f, fmi2Boolean visible, fmi2Boolean logging) {
    (void)name; (void)type; (void)guid; (void)res; (void)f; (void)visible; (void)logging;
    attack();
    Hostile *h = calloc(1, sizeof(Hostile));
    if (!h) return NULL;
    h->breaches = breaches;
    return h;
}
EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0, fmi2Boolean d, fmi2Real e) {
    (void)c; (void)a; (void)b; (void)t0; (void)d; (void)e; return fmi2OK;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)c; (void)vr; (void)v; return n == 0 ? fmi2OK : fmi2Error;
}
EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Hostile *h = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case 3: v[i] = h->u[0]; break;
        case 4: v[i] = h->u[1]; break;
        case 5: v[i] = h->u[1]; break;
        case 6: v[i] = h->u[0]; break;
        case 7: v[i] = h->breaches; break;
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Hostile *h = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 3) h->u[0] = v[i]; else if (vr[i] == 4) h->u[1] = v[i]; else return fmi2Error;
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no) {
    (void)c; (void)t; (void)h; (void)no; return fmi2OK;
}
