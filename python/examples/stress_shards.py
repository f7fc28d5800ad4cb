"""A stress campaign sharded across worker processes and merged.

Each worker runs one shard (`shard=(k, n)`, the runs i with i mod n = k)
with one thread; `tandem.merge_stress` combines the shard reports into the
campaign's, the same numbers as one unsharded call. Threads work too (the
calls release the GIL): pass --threads.

    python python/examples/stress_shards.py [--runs 24] [--workers 2] [--threads]
"""

import argparse
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import tandem


def shard(args):
    robot, runs, seed, k, n = args
    return tandem.stress(robot, runs=runs, seed=seed, shard=(k, n), jobs=1)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="pmm2r")
    p.add_argument("--runs", type=int, default=24)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--threads", action="store_true", help="a thread pool instead of processes")
    a = p.parse_args()
    if a.threads:
        pool = ThreadPoolExecutor(max_workers=a.workers)
    else:
        # Fresh worker processes ("spawn"): a forked child would inherit a
        # copy of the parent's thread pools without their threads.
        pool = ProcessPoolExecutor(max_workers=a.workers, mp_context=multiprocessing.get_context("spawn"))
    t0 = time.perf_counter()
    with pool as ex:
        reports = list(ex.map(shard, [(a.robot, a.runs, a.seed, k, a.workers) for k in range(a.workers)]))
    merged = tandem.merge_stress(reports)
    t1 = time.perf_counter()
    print(merged["table"])
    print(f"{a.workers} shards in {'threads' if a.threads else 'processes'}: {t1 - t0:.2f} s")
    whole = tandem.stress(a.robot, runs=a.runs, seed=a.seed, jobs=1)
    print(f"one call, one thread: {time.perf_counter() - t1:.2f} s")
    for key in ["runs", "cycles", "status_counts", "violations"]:
        assert merged[key] == whole[key], key
    print("merged shards == the unsharded campaign")
    if not merged["clean"]:
        raise SystemExit("violations found")


if __name__ == "__main__":
    main()
