"""``lsmetro bench NAME [--json]``: speed and memory benchmarks that print JSON."""
from __future__ import annotations

import importlib
import json
import pkgutil


def register(sub) -> None:
    import lsmetro_ros.bench as bench_pkg

    p = sub.add_parser('bench', help='benchmarks (print one JSON object)')
    bsub = p.add_subparsers(dest='bench_name', metavar='NAME', required=True)
    for mod in sorted(pkgutil.iter_modules(bench_pkg.__path__), key=lambda m: m.name):
        module = importlib.import_module(f'lsmetro_ros.bench.{mod.name}')
        doc = (module.__doc__ or '').strip().splitlines()
        bp = bsub.add_parser(mod.name, help=doc[0] if doc else mod.name,
                             description=module.__doc__)
        bp.add_argument('--json', action='store_true', help='print only the JSON object')
        module.add_arguments(bp)
        bp.set_defaults(func=_runner(module))


def _runner(module):
    def run(args) -> int:
        result = module.run(args)
        print(json.dumps(result, indent=None if args.json else 2, default=float))
        return 0

    return run
