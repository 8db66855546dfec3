"""A campaign: independent seeded runs on Dask distributed, one result file per run.

Each run is a call (a module-level function and its keyword arguments) and the fields that
determine its result (`Run.key`). Its record goes to `<out>/runs/<name>.json`, the name made
of those fields and the code version, written by the client as each run ends (a worker
holds nothing). A campaign started again skips the runs whose file is there, so a crash or
Ctrl-C loses only the runs under way; a worker that dies has its runs retried elsewhere by
the scheduler, and a run's file is written once. A run that raises is recorded with its
error and does not end the campaign. Reports are merged from the files, so two campaigns of
the same runs give the same report; wall times and where it ran stay under `timing`.
"""

import hashlib
import importlib
import json
import os
import socket
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from space_id_bringup.progress import Progress
from space_id_common.threads import one_blas_thread

ROOT = Path(__file__).resolve().parent.parent
# what a run's result depends on: the sources of every package and the configuration
VERSIONED = ('space_id_common', 'space_id_sim', 'space_id_control', 'space_id_estimator',
             'space_id_bringup', 'space_id_experiments', 'config')


class CampaignError(Exception):
    """The campaign could not run (no scheduler at the address, an unwritable folder)."""


def code_version(root: Path = ROOT) -> str:
    """A digest of the sources and configuration that make a run's result (12 hex)."""
    digest = hashlib.sha256()
    for top in VERSIONED:
        for path in sorted((root / top).rglob('*')):
            if path.is_file() and path.suffix in ('.py', '.yaml', '.urdf', '.xml') and \
                    '__pycache__' not in path.parts:
                digest.update(str(path.relative_to(root)).encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def _token(value) -> str:
    """A key field as a file-name part."""
    if isinstance(value, (list, tuple)):
        return '+'.join(_token(v) for v in value)
    if isinstance(value, float):
        return f'{value:g}'
    return str(value).replace('/', '-').replace(' ', '-')


@dataclass(frozen=True)
class Run:
    """One seeded run: `key` the fields that determine it (in name order), `function`
    'module:callable' and its keyword arguments (`kwargs`, plain data)."""

    key: dict
    function: str
    kwargs: dict = field(default_factory=dict)

    def name(self, version: str) -> str:
        """The file name: the key's values, a digest of the whole call, the code version
        (a field the name leaves out still gives another name)."""
        call = json.dumps([self.key, self.function, self.kwargs], sort_keys=True,
                          default=str)
        digest = hashlib.sha256(call.encode()).hexdigest()[:8]
        stem = '_'.join(_token(v) for v in self.key.values() if v is not None)
        return f'{stem}_{digest}_{version}'


def execute(function: str, kwargs: dict) -> dict:
    """Run one call (on a worker): its record, with the error in place of the result
    where it raised, and its wall time and host under `timing`."""
    start = time.perf_counter()
    record = {'result': None, 'error': None}
    try:
        module, _, name = function.partition(':')
        record['result'] = getattr(importlib.import_module(module), name)(**kwargs)
    except Exception as exc:  # recorded with the run, the campaign goes on
        record['error'] = f'{type(exc).__name__}: {exc}'
        record['traceback'] = traceback.format_exc(limit=8)
    record['timing'] = {'wall_s': time.perf_counter() - start,
                        'host': f'{socket.gethostname()}:{os.getpid()}'}
    return record


def plain(value):
    """Arrays (and numpy scalars) as lists and numbers, for a run's JSON file."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _write(path: Path, record: dict) -> None:
    """The record to `path` at once (a file there is always whole)."""
    temporary = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    temporary.write_text(json.dumps(record, indent=1) + '\n')
    os.replace(temporary, path)


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f'{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}'


class Campaign:
    """Runs of one experiment in `out`/runs: on a LocalCluster of `workers` processes
    (default: this machine's cores), on the Dask scheduler at `scheduler`, or (workers 0)
    one after another in this process."""

    def __init__(self, label: str, out: Path, workers: int | None = None,
                 scheduler: str | None = None, progress: bool = True) -> None:
        if workers is not None and workers < 0:
            raise CampaignError(f'--workers: must be >= 0 (got {workers})')
        self.label, self.out = label, Path(out)
        self.folder = self.out / 'runs'
        self.workers = (os.cpu_count() or 1) if workers is None else workers
        self.scheduler = scheduler
        self.progress = progress
        self.version = code_version()
        self.timing: dict = {}

    def path(self, run: Run) -> Path:
        return self.folder / f'{run.name(self.version)}.json'

    def run(self, runs: list[Run]) -> list[dict]:
        """Every run's record (in the order given), the missing ones run first."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CampaignError(f'--out: cannot write {self.folder} ({exc})') from None
        todo = [run for run in runs if not self.path(run).exists()]
        start = time.perf_counter()
        where = 'this process' if not todo else self._where()
        bar = Progress(len(todo), self.label, unit='runs',
                       stream=sys.stderr if self.progress else _Silent())
        self._done, self._failed, self._start = 0, 0, start
        try:
            if todo and self.scheduler is None and self.workers == 0:
                for run in todo:
                    self._record(run, execute(run.function, run.kwargs), bar)
            elif todo:
                self._distributed(todo, bar)
        finally:
            bar.close()
        records = [json.loads(self.path(run).read_text()) for run in runs]
        self.timing = {'wall_s': time.perf_counter() - start, 'where': where,
                       'ran': len(todo), 'skipped': len(runs) - len(todo),
                       'version': self.version, 'out': str(self.out),
                       'runs_wall_s': {self.path(r).stem: rec['timing']['wall_s']
                                       for r, rec in zip(runs, records, strict=True)}}
        return records

    def _where(self) -> str:
        if self.scheduler is not None:
            return f'scheduler {self.scheduler}'
        if self.workers == 0:
            return 'this process'
        return f'LocalCluster of {self.workers} workers'

    def _record(self, run: Run, record: dict, bar: Progress) -> None:
        record = {'key': run.key, 'function': run.function, 'kwargs': run.kwargs,
                  'version': self.version, **record}
        _write(self.path(run), record)
        self._done += 1
        self._failed += record['error'] is not None
        elapsed = time.perf_counter() - self._start
        left = elapsed / self._done * (bar.total - self._done)
        bar.update(self._done, f'{self._failed} failed, {_clock(left)} left', force=True)

    def _distributed(self, todo: list[Run], bar: Progress) -> None:
        import dask
        from distributed import Client, LocalCluster, as_completed

        one_blas_thread()  # before the workers start: a LocalCluster's inherit it
        cluster = None
        try:
            if self.scheduler is not None:
                # (how long to try: Dask's connect timeout, 30 s unless configured)
                client = Client(self.scheduler, timeout=dask.config.get(
                    'distributed.comm.timeouts.connect'))
            else:
                # (its HTTP server on a free port: two campaigns on a host never collide)
                cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                       processes=True, dashboard_address=':0')
                client = Client(cluster)
        except OSError as exc:
            raise CampaignError(f'--scheduler: no Dask scheduler at {self.scheduler} '
                                f'({exc})') from None
        try:
            futures = {client.submit(execute, run.function, run.kwargs, pure=False): run
                       for run in todo}
            for future in as_completed(futures):
                run = futures.pop(future)
                try:
                    record = future.result()
                except Exception as exc:  # the worker died too often (KilledWorker)
                    record = {'result': None, 'error': f'{type(exc).__name__}: {exc}',
                              'timing': {'wall_s': 0.0, 'host': None}}
                self._record(run, record, bar)
                future.release()
        finally:
            for future in futures:
                future.cancel()
            client.close()
            if cluster is not None:
                cluster.close()


class _Silent:
    """A stream that is no terminal (no progress line)."""

    def isatty(self) -> bool:
        return False

    def write(self, _text: str) -> None:
        pass

    def flush(self) -> None:
        pass


def failures(records: list[dict]) -> list[dict]:
    """The runs that raised: their key (seed, target) and error, for the report."""
    return [{**record['key'], 'error': record['error']} for record in records
            if record['error'] is not None]


def failure_lines(report: dict) -> list[str]:
    """The report's failed runs, a line each (for the text reports)."""
    return [f"run failed: {', '.join(f'{k} {v}' for k, v in f.items() if k != 'error')}: "
            f"{f['error']}" for f in report.get('failures', [])]

