/* Worker threads kept between calls (pool.c): parallel_for and run_tiles
 * (schedule.c) hand them jobs instead of starting threads each time. */
#ifndef TESSERA_POOL_H
#define TESSERA_POOL_H

#include <stdint.h>

/* A job: items [0, items) claimed one at a time by the threads it runs on. */
typedef struct PoolJob PoolJob;

/* One thread's part of a job, called with `first`, an item it has claimed.
 * It claims the rest with pool_claim until that gives -1 and reports every
 * item it claimed with pool_finish: the job's caller returns (and ctx may go)
 * once all are reported, so ctx must not be touched after the thread's last
 * pool_finish. `seat` is 0 on the calling thread and unique in [0, threads)
 * among the job's threads (a row of per-thread statistics). */
typedef void (*PoolTask)(PoolJob *job, void *ctx, int seat, int64_t first);

/* With TESSERA_POOL=0 the threads are started per job instead: detached (a
 * thread that starts late finds nothing to claim, and nobody waits for it)
 * or joined before pool_run returns (how render_tiles ran before the pool). */
typedef enum { SPAWN_DETACHED, SPAWN_JOINED } SpawnRule;

/* task over [0, items) on up to `threads` threads, the calling one among
 * them; returns when every item is reported. The calling thread claims items
 * as the others do, so a job never waits for a thread the OS has not run yet. */
static void pool_run(int threads, int64_t items, PoolTask task, void *ctx, SpawnRule spawn);
/* The next unclaimed item of the job, or -1 when none is left. */
static int64_t pool_claim(PoolJob *job);
/* `items` claimed items done (0 is allowed). */
static void pool_finish(PoolJob *job, int64_t items);

typedef struct {
    int pooled;              /* 0 under TESSERA_POOL=0 */
    int workers;             /* pool threads alive in this process (none in a forked child at first) */
    int64_t threads_started; /* every thread the kernels started since load, pooled or per job */
    int64_t jobs;            /* jobs since load that had more than one thread */
} PoolCounts;

static PoolCounts pool_counts(void);
/* Reads TESSERA_POOL and makes a forked child start with an empty pool (module load). */
static void pool_init(void);

#endif
