"""What every benchmark shares: ``--smoke``, ``--domain``, and timing a call."""

import itertools
import sys
import time


def add_smoke(parser, argv, **tiny):
    """Give ``parser`` a ``--smoke`` flag: when ``argv`` has it, ``tiny`` replaces the
    defaults (options given explicitly still win)."""
    parser.add_argument('--smoke', action='store_true',
                        help='tiny sizes, seconds in all: checks that the benchmark runs '
                        f'({", ".join(f"{k}={v}" for k, v in tiny.items())})')
    if '--smoke' in (sys.argv[1:] if argv is None else argv):
        parser.set_defaults(**tiny)


def add_domain(parser):
    parser.add_argument('--domain', type=int, default=None,
                        help='run every configuration in this ROS_DOMAIN_ID, one after the '
                        'other (default: a private one per configuration)')


def domains(args, first):
    """The ROS_DOMAIN_ID of each configuration in turn: ``--domain``, or first, first + 1..."""
    return itertools.repeat(args.domain) if args.domain is not None else itertools.count(first)


def times_ms(fn, repeat):
    """Wall times [ms] of ``repeat`` calls of ``fn()``."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - t))
    return times
