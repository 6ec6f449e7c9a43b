/* Worker threads kept between calls. A frame runs a dozen parallel loops and
 * one or more render_tiles calls; each used to start its threads, tens of
 * microseconds apiece plus the wait for the OS to run them. Idle workers
 * sleep on a condition variable rather than spin: on a shared 2-core machine
 * a spinning worker holds the core that the frame's other thread needs.
 *
 * A job is a range of items that its threads claim one at a time, the
 * calling thread among them, so a job whose workers are late or busy with
 * another caller's job is done by whoever is running. Jobs of concurrent
 * callers queue; the pool serves the oldest with seats left. A job lives on
 * the heap with a reference per thread seated in it: a worker seated after
 * the work is over finds nothing to claim and drops its reference, and the
 * caller does not wait for it. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE               /* pthread_setname_np; Python.h sets it in module.c */
#endif
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include "limits.h"
#include "pool.h"

struct PoolJob {
    PoolTask task;
    void *ctx;
    int64_t items;
    int seats;                  /* threads the job may run on, the caller's included */
    int alone;                  /* runs on the calling thread only: nobody to signal */
    atomic_llong next;          /* the next item to claim */
    atomic_llong finished;      /* items reported */
    atomic_int seated;
    atomic_int refs;            /* the caller's and each seated thread's; the last one frees the job */
    struct PoolJob *queued_next;
    int queued;                 /* in pool.queue; both under pool.lock */
    pthread_mutex_t lock;
    pthread_cond_t all_finished;
};

static struct {
    pthread_mutex_t lock;
    pthread_cond_t wake;        /* a job was queued */
    PoolJob *queue;             /* jobs with seats left, oldest first */
    int workers, sleeping;
    int pooled;                 /* 0: threads started per job (TESSERA_POOL=0) */
    atomic_llong threads_started;
    atomic_llong jobs;          /* run on more than one thread */
} pool = {.lock = PTHREAD_MUTEX_INITIALIZER, .wake = PTHREAD_COND_INITIALIZER, .pooled = 1};

static int64_t pool_claim(PoolJob *job)
{
    int64_t item = atomic_fetch_add(&job->next, 1);
    return item < job->items ? item : -1;
}

static void pool_finish(PoolJob *job, int64_t items)
{
    if (items <= 0 || atomic_fetch_add(&job->finished, items) + items < job->items || job->alone) return;
    pthread_mutex_lock(&job->lock);
    pthread_cond_signal(&job->all_finished);
    pthread_mutex_unlock(&job->lock);
}

static void job_release(PoolJob *job)
{
    if (atomic_fetch_sub(&job->refs, 1) != 1) return;
    pthread_mutex_destroy(&job->lock);
    pthread_cond_destroy(&job->all_finished);
    free(job);
}

/* A seated thread's part. The task runs only with an item claimed: until it
 * reports that item the caller waits, so the caller's ctx is still there. */
static void job_sit(PoolJob *job, int seat)
{
    int64_t first = pool_claim(job);
    if (first >= 0) job->task(job, job->ctx, seat, first);
    job_release(job);
}

static void queue_append(PoolJob *job)
{
    PoolJob **at = &pool.queue;
    while (*at) at = &(*at)->queued_next;
    job->queued_next = NULL;
    job->queued = 1;
    *at = job;
}

static void queue_remove(PoolJob *job)
{
    if (!job->queued) return;
    PoolJob **at = &pool.queue;
    while (*at != job) at = &(*at)->queued_next;
    *at = job->queued_next;
    job->queued = 0;
}

static void *pool_worker(void *unused)
{
    pthread_setname_np(pthread_self(), "tessera-pool");
    pthread_mutex_lock(&pool.lock);
    for (;;) {
        PoolJob *job = pool.queue;
        if (!job) {
            pool.sleeping++;
            pthread_cond_wait(&pool.wake, &pool.lock);
            pool.sleeping--;
            continue;
        }
        int seat = atomic_fetch_add(&job->seated, 1);
        if (seat + 1 >= job->seats) queue_remove(job);
        atomic_fetch_add(&job->refs, 1);
        pthread_mutex_unlock(&pool.lock);
        job_sit(job, seat);
        pthread_mutex_lock(&pool.lock);
    }
    return NULL;
}

static void *spawned_helper(void *arg)
{
    PoolJob *job = arg;
    job_sit(job, atomic_fetch_add(&job->seated, 1));
    return NULL;
}

/* A thread with the asynchronous signals blocked, so that they reach Python's
 * threads (a Ctrl+C taken by a worker would not interrupt the main thread's
 * wait); faults stay with the thread that faults, for faulthandler. */
static int start_thread(void *(*fn)(void *), void *arg, int detached, pthread_t *handle)
{
    static const int faults[] = {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT, SIGTRAP};
    pthread_attr_t attr;
    pthread_t ignored;
    sigset_t blocked, previous;
    if (pthread_attr_init(&attr) != 0) return -1;
    if (detached) pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
    sigfillset(&blocked);
    for (size_t i = 0; i < sizeof faults / sizeof faults[0]; i++) sigdelset(&blocked, faults[i]);
    pthread_sigmask(SIG_SETMASK, &blocked, &previous);
    int rc = pthread_create(handle ? handle : &ignored, &attr, fn, arg);
    pthread_sigmask(SIG_SETMASK, &previous, NULL);
    pthread_attr_destroy(&attr);
    if (rc != 0) return -1;
    atomic_fetch_add(&pool.threads_started, 1);
    return 0;
}

/* Under pool.lock: workers up to `wanted`, never more than POOL_MAX_WORKERS. */
static void pool_grow(int wanted)
{
    if (wanted > POOL_MAX_WORKERS) wanted = POOL_MAX_WORKERS;
    while (pool.workers < wanted && start_thread(pool_worker, NULL, 1, NULL) == 0) pool.workers++;
}

static void pool_run(int threads, int64_t items, PoolTask task, void *ctx, SpawnRule spawn)
{
    if (items <= 0) return;
    if (threads > MAX_THREADS) threads = MAX_THREADS;
    if (threads > items) threads = (int)items;
    PoolJob *job = threads > 1 ? calloc(1, sizeof *job) : NULL;
    if (job && pthread_mutex_init(&job->lock, NULL) != 0) {
        free(job);
        job = NULL;
    }
    if (!job) {                 /* one thread, or no memory for more */
        PoolJob alone = {.task = task, .ctx = ctx, .items = items, .seats = 1, .alone = 1};
        atomic_init(&alone.next, 1);
        task(&alone, ctx, 0, 0);
        return;
    }
    pthread_cond_init(&job->all_finished, NULL);
    atomic_fetch_add(&pool.jobs, 1);
    job->task = task;
    job->ctx = ctx;
    job->items = items;
    job->seats = threads;
    atomic_init(&job->next, 0);
    atomic_init(&job->finished, 0);
    atomic_init(&job->seated, 1);       /* seat 0: this thread */
    atomic_init(&job->refs, 1);
    pthread_t joinable[MAX_THREADS];
    int to_join = 0;
    if (pool.pooled) {
        pthread_mutex_lock(&pool.lock);
        pool_grow(threads - 1);
        queue_append(job);
        int wake = threads - 1 < pool.sleeping ? threads - 1 : pool.sleeping;
        pthread_mutex_unlock(&pool.lock);
        /* after the unlock, so that a woken worker does not block on the lock
         * at once; one that sleeps after the unlock has seen the job first */
        for (int i = 0; i < wake; i++) pthread_cond_signal(&pool.wake);
    } else {
        for (int i = 1; i < threads; i++) {
            atomic_fetch_add(&job->refs, 1);
            int joined = spawn == SPAWN_JOINED;
            if (start_thread(spawned_helper, job, !joined, joined ? &joinable[to_join] : NULL) != 0) {
                atomic_fetch_sub(&job->refs, 1);    /* this thread claims its items */
                break;
            }
            to_join += joined;
        }
    }
    int64_t first = pool_claim(job);
    if (first >= 0) task(job, ctx, 0, first);
    if (pool.pooled) {          /* every item is claimed: no worker need sit down any more */
        pthread_mutex_lock(&pool.lock);
        queue_remove(job);
        pthread_mutex_unlock(&pool.lock);
    }
    if (atomic_load(&job->finished) < items) {
        pthread_mutex_lock(&job->lock);
        while (atomic_load(&job->finished) < items) pthread_cond_wait(&job->all_finished, &job->lock);
        pthread_mutex_unlock(&job->lock);
    }
    for (int i = 0; i < to_join; i++) pthread_join(joinable[i], NULL);
    job_release(job);
}

static PoolCounts pool_counts(void)
{
    pthread_mutex_lock(&pool.lock);
    PoolCounts counts = {pool.pooled, pool.workers, atomic_load(&pool.threads_started), atomic_load(&pool.jobs)};
    pthread_mutex_unlock(&pool.lock);
    return counts;
}

/* fork() copies only the thread that calls it. The lock is held across the
 * fork so that the child's copy is consistent; the child then has no worker,
 * and the queued jobs are those of threads that do not exist there. */
static void pool_before_fork(void) { pthread_mutex_lock(&pool.lock); }
static void pool_after_fork_in_parent(void) { pthread_mutex_unlock(&pool.lock); }

static void pool_after_fork_in_child(void)
{
    pool.queue = NULL;
    pool.workers = pool.sleeping = 0;
    pthread_cond_init(&pool.wake, NULL);    /* its waiters stayed in the parent */
    pthread_mutex_unlock(&pool.lock);
}

static void pool_register_fork_handlers(void)
{
    pthread_atfork(pool_before_fork, pool_after_fork_in_parent, pool_after_fork_in_child);
}

static void pool_init(void)
{
    static pthread_once_t once = PTHREAD_ONCE_INIT;
    const char *mode = getenv("TESSERA_POOL");
    pool.pooled = !(mode && strcmp(mode, "0") == 0);
    pthread_once(&once, pool_register_fork_handlers);
}
