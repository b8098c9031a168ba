"""``lsmetro launch GRAPH.yaml``: start a node graph, one process per node (as ``ros2 launch``).

Every node runs as ``python -m lsmetro_ros.cli.run EXECUTABLE --ros-args ...``; its output
is prefixed with ``[name]``.  Ctrl-C or SIGTERM stops every node (SIGINT, then SIGTERM and
SIGKILL after ``--grace`` seconds).  A node that exits on its own is reported with its exit
code; a node marked ``required: true`` takes the whole graph down with it.  The exit code is
1 when a node died with a non-zero code, else 0.

Graph file (``config/graphs/cell.yaml``)::

    graph: cell
    parameters: {scenario: rlshs-field, seed: 0}    # optional: given to every node
    nodes:
      - name: sim_clock                # ROS node name (__node:=)
        executable: sim_clock          # a module of lsmetro_ros/nodes (lsmetro run --list)
        parameters:                    # params files (relative to the graph file, then to
          - ../params/sim_clock.yaml   # the package config/ folder) and/or inline mappings
          - {rate: 20.0}
        remap: {/clock: /clock}        # optional: from -> to
        required: true                 # optional: its death stops the graph
        args: []                       # optional: extra arguments after --ros-args

Example::

    lsmetro launch config/graphs/cell.yaml
    lsmetro launch config/graphs/cell.yaml --set seed=3 --set scenario=rlshs-mnct
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from lsmetro_ros.errors import FileFormatError


def register(sub) -> None:
    p = sub.add_parser('launch', help='start a node graph (YAML) as separate processes',
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('graph', metavar='GRAPH.yaml', help='node graph file (config/graphs/)')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='a parameter given to every node (YAML value), repeatable')
    p.add_argument('--grace', type=float, default=10.0,
                   help='seconds between SIGINT and SIGTERM when stopping (default 10)')
    p.add_argument('--dry-run', action='store_true',
                   help='print the command of each node and exit')
    p.set_defaults(func=run)


def load_graph(path, *, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Read and validate a graph file: ``{'graph': str, 'nodes': [node dicts]}``.

    Each node dict gets ``param_files`` (resolved paths) and ``params`` (merged inline
    parameters: graph-wide, then the node's, then ``overrides``).
    """
    from lsmetro_ros.cli.run import list_nodes
    from lsmetro_ros.io.configs import load_graph_file

    path = Path(path)
    data = load_graph_file(path)   # unknown keys and wrong types refused by key path
    if not isinstance(data, dict) or not isinstance(data.get('nodes'), list) or \
            not data['nodes']:
        raise FileFormatError(path, 'expected a mapping with a non-empty list of nodes',
                              'nodes')
    common = data.get('parameters') or {}
    if not isinstance(common, dict):
        raise FileFormatError(path, 'expected a mapping', 'parameters')
    known = list_nodes()
    nodes, seen = [], set()
    for k, n in enumerate(data['nodes']):
        key = f'nodes[{k}]'
        if not isinstance(n, dict):
            raise FileFormatError(path, 'expected a mapping', key)
        exe = n.get('executable')
        if exe not in known:
            raise FileFormatError(path, f'expected one of {", ".join(known)}, got {exe!r}',
                                  f'{key}.executable')
        name = str(n.get('name', exe))
        if name in seen:
            raise FileFormatError(path, f'node name {name!r} used twice', f'{key}.name')
        seen.add(name)
        files, params = [], dict(common)
        plist = n.get('parameters') or []
        if not isinstance(plist, list):
            raise FileFormatError(path, 'expected a list of files and mappings',
                                  f'{key}.parameters')
        for j, item in enumerate(plist):
            if isinstance(item, dict):
                params.update(item)
            elif isinstance(item, str):
                files.append(_resolve_file(path, item, f'{key}.parameters[{j}]'))
            else:
                raise FileFormatError(path, 'expected a file name or a mapping',
                                      f'{key}.parameters[{j}]')
        params.update(overrides or {})
        remap = n.get('remap') or {}
        if not isinstance(remap, dict):
            raise FileFormatError(path, 'expected a mapping from -> to', f'{key}.remap')
        nodes.append({'name': name, 'executable': exe, 'param_files': files,
                      'params': params, 'remap': {str(a): str(b) for a, b in remap.items()},
                      'required': bool(n.get('required', False)),
                      'args': [str(a) for a in n.get('args') or []]})
    return {'graph': str(data.get('graph', path.stem)), 'path': str(path), 'nodes': nodes}


def _resolve_file(graph_path: Path, name: str, key: str) -> Path:
    from lsmetro_ros.paths import config_dir

    p = Path(name)
    for cand in ([p] if p.is_absolute() else [graph_path.parent / p, config_dir() / p,
                                              config_dir() / 'params' / p]):
        if cand.is_file():
            return cand.resolve()
    raise FileFormatError(graph_path, f'parameter file {name!r} not found', key)


def node_command(node: dict[str, Any], params_file: Path | None = None) -> list[str]:
    """The argv that starts one node of a loaded graph."""
    import sys

    cmd = [sys.executable, '-u', '-m', 'lsmetro_ros.cli.run', node['executable'],
           '--ros-args', '-r', f'__node:={node["name"]}']
    for f in node['param_files']:
        cmd += ['--params-file', str(f)]
    if params_file is not None:
        cmd += ['--params-file', str(params_file)]
    for a, b in node['remap'].items():
        cmd += ['-r', f'{a}:={b}']
    return cmd + node['args']


def _parse_set(items: list[str]) -> dict[str, Any]:
    from lsmetro_ros.io.schema import parse_yaml

    out = {}
    for s in items:
        if '=' not in s:
            raise FileFormatError('--set', f'expected KEY=VALUE, got {s!r}')
        k, v = s.split('=', 1)
        out[k.strip()] = parse_yaml(v, f'--set {k.strip()}')   # aliases bounded
    return out


def run(args) -> int:
    import tempfile

    graph = load_graph(args.graph, overrides=_parse_set(args.set))
    with tempfile.TemporaryDirectory(prefix='lsmetro_launch_') as tmp:
        cmds = []
        for node in graph['nodes']:
            pf = None
            if node['params']:
                import yaml

                pf = Path(tmp) / f'{node["name"]}.yaml'
                pf.write_text(yaml.safe_dump({'/**': {'ros__parameters': node['params']}}))
            cmds.append((node, node_command(node, pf)))
        if args.dry_run:
            import shlex

            for node, cmd in cmds:
                print(f'{node["name"]}: {shlex.join(cmd)}')
            return 0
        return Launcher(cmds, grace_s=args.grace).run()


class Launcher:
    """Runs the node processes, relays their output, stops them on a signal."""

    def __init__(self, cmds, *, grace_s: float = 10.0):
        self.cmds, self.grace_s = cmds, grace_s
        self.procs: list[tuple[dict, Any]] = []
        self._stop = False
        self._signal = None

    def _relay(self, name, stream, out):
        for line in iter(stream.readline, ''):
            out.write(f'[{name}] {line}')
            out.flush()
        stream.close()

    def run(self) -> int:
        """Start every node; on a signal or a required node's exit stop all; 1 if any failed."""
        import signal
        import subprocess
        import sys
        import threading
        import time

        def on_signal(signum, frame):
            self._stop = True
            self._signal = signum

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        threads, failed = [], False
        try:
            for node, cmd in self.cmds:
                # own process group: the terminal's Ctrl-C reaches the launcher only, which
                # then stops the nodes in order
                p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1, start_new_session=True)
                self.procs.append((node, p))
                t = threading.Thread(target=self._relay, args=(node['name'], p.stdout,
                                                               sys.stdout), daemon=True)
                t.start()
                threads.append(t)
                print(f'launch: started {node["name"]} (pid {p.pid})', file=sys.stderr,
                      flush=True)
            alive = {p.pid for _, p in self.procs}
            while alive and not self._stop:
                for node, p in self.procs:
                    if p.pid in alive and p.poll() is not None:
                        alive.discard(p.pid)
                        rc = p.returncode
                        failed |= rc != 0
                        print(f'launch: node {node["name"]} (pid {p.pid}) died with exit code '
                              f'{rc}' if rc != 0 else
                              f'launch: node {node["name"]} (pid {p.pid}) exited (code 0)',
                              file=sys.stderr, flush=True)
                        if node['required']:
                            print(f'launch: {node["name"]} is required: stopping the graph',
                                  file=sys.stderr, flush=True)
                            self._stop = True
                time.sleep(0.1)
            if self._stop:
                why = {signal.SIGINT: 'SIGINT', signal.SIGTERM: 'SIGTERM'}.get(self._signal,
                                                                               'required node')
                print(f'launch: {why}: stopping {len(alive)} node(s)', file=sys.stderr,
                      flush=True)
            self.stop_all()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            for t in threads:
                t.join(timeout=2.0)
        return 1 if failed else 0

    def stop_all(self) -> None:
        """SIGINT every live node, then SIGTERM and SIGKILL after the grace period."""
        import os
        import signal
        import sys
        import time

        for sig, wait in ((signal.SIGINT, self.grace_s), (signal.SIGTERM, 3.0),
                          (signal.SIGKILL, 3.0)):
            live = [(n, p) for n, p in self.procs if p.poll() is None]
            if not live:
                return
            for _, p in live:
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(p.poll() is None for _, p in live):
                time.sleep(0.05)
            if sig != signal.SIGINT:
                for n, p in live:
                    if p.poll() is not None:
                        print(f'launch: {n["name"]} needed {signal.Signals(sig).name}',
                              file=sys.stderr, flush=True)
