"""Measure the tuned adaptive fuzzy preset against the issue's targets and print pass/fail per target.

    python scripts/bench_tuned.py            # 2-link 20 % / 50 % (30 s) and every shipped larger arm
    python scripts/bench_tuned.py --no-arms  # the 2-link cases only

Prints the derived settings of the 2-link 50 % case, one line per run, then
the targets; exits with 1 if a target fails. All the work is
:func:`afcontrol.reproduce.beyond.measure`.
"""

from __future__ import annotations

import argparse
import sys

from afcontrol.reproduce.beyond import measure


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-arms", action="store_true", help="skip the larger-arm scenarios")
    args = ap.parse_args(argv)
    m = measure(echo=print, arms=not args.no_arms)
    print()
    print(m["two_link"][0.5]["tuned AFC"].tuning.explain())
    print()
    for t in m["targets"]:
        print(f"[{'PASS' if t['passed'] else 'FAIL'}] {t['target']}\n       {t['measured']}")
    failed = sum(not t["passed"] for t in m["targets"])
    print(f"\n{len(m['targets']) - failed}/{len(m['targets'])} targets met in {m['wall_time']:.1f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
