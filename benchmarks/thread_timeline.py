#!/usr/bin/env python3
"""CPU use of a command over time, per thread name (the pavemap threads are named:
vo-prefetch, rig-prefetch, map-stereo, map-tiles; the main thread has the binary's name).

    benchmarks/thread_timeline.py [--interval S] [--log FILE] -- COMMAND ARGS...

Prints one line per interval: seconds since the start, the process's CPU (100 % = one core)
and each thread name's share, read from /proc/PID/task/*/stat. Child processes (e.g. the
plots stage's Python) are not counted: where the total is under the core count, either
the threads waited or another process had the cores. The command's output goes to --log
(default: /dev/null).
"""
import argparse
import os
import subprocess
import sys
import time


def thread_cpu_ticks(pid):
    """{(tid, name): utime + stime in clock ticks} of the process's threads."""
    ticks = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{tid}/stat') as f:
                stat = f.read()
        except OSError:
            continue  # the thread ended
        name = stat[stat.index('(') + 1:stat.rindex(')')]
        fields = stat[stat.rindex(')') + 2:].split()
        ticks[(tid, name)] = int(fields[11]) + int(fields[12])
    return ticks


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--interval', type=float, default=0.5)
    parser.add_argument('--log', default=os.devnull)
    parser.add_argument('command', nargs=argparse.REMAINDER)
    args = parser.parse_args()
    command = args.command[1:] if args.command[:1] == ['--'] else args.command
    if not command:
        parser.error('no command given')
    hz = os.sysconf('SC_CLK_TCK')
    with open(args.log, 'w') as log:
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
        start = last = time.time()
        previous = {}
        while process.poll() is None:
            time.sleep(args.interval)
            try:
                current = thread_cpu_ticks(process.pid)
            except OSError:
                break  # the process ended
            now = time.time()
            elapsed, last = now - last, now
            by_name = {}
            for key, value in current.items():
                by_name[key[1]] = by_name.get(key[1], 0) + (value - previous.get(key, 0)) / hz
            previous = current
            total = sum(by_name.values())
            shares = ' '.join(f'{name}:{100 * cpu / elapsed:.0f}'
                              for name, cpu in sorted(by_name.items()) if cpu > 0.01)
            print(f'{now - start:6.1f} {100 * total / elapsed:5.0f}% {shares}', flush=True)
    return process.wait()


if __name__ == '__main__':
    sys.exit(main())
