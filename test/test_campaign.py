"""Campaigns on Dask: one file per run named by what determines it, a second start runs only
the missing runs, a run that raises is recorded and the campaign goes on, and the merged
report of the same runs is the same serially, on a LocalCluster and on a `dask scheduler`
with `dask worker` processes, also when one of those workers is killed mid-campaign."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from space_id_experiments.campaign import Campaign, Run, code_version, failures

BIN = Path(sys.executable).parent
# a 6-run calibration short enough for a test (2 targets x 3 seeds, 4 s each)
CALIBRATION = ['experiment', 'calibration', '--seeds', '3', '--targets', 'target_a',
               'target_c', '--duration', '4', '--sets', 'fused', '--json']


def _toy(values) -> list[Run]:
    """Runs of a stdlib call (importable on any worker): json.loads of each text."""
    return [Run({'experiment': 'toy', 'seed': f'seed{i:03d}'}, 'json:loads', {'s': text})
            for i, text in enumerate(values)]


def test_a_run_file_is_named_by_what_determines_it():
    run = Run({'experiment': 'calibration', 'target': 'target_a', 'noise': 'nominal',
               'sensors': None, 'seed': 'seed003', 'sets': ['fused']},
              'space_id_experiments.identification:case_run', {'seed': 3, 'window': None})
    name = run.name('abc')
    assert name.startswith('calibration_target_a_nominal_seed003_fused_')
    assert name.endswith('_abc')
    # a field the name leaves out (the window) still gives another name; the version too
    other = Run(run.key, run.function, {'seed': 3, 'window': 4.0})
    assert other.name('abc') != name and run.name('abd') != name
    assert code_version() == code_version() and len(code_version()) == 12


def test_a_second_start_runs_only_the_missing_runs_and_a_raise_is_recorded(tmp_path):
    runs = _toy(['1', '[2, 3]', 'not json', '{"a": 4}'])
    first = Campaign('toy', tmp_path, workers=0, progress=False)
    records = first.run(runs)
    assert [r['result'] for r in records] == [1, [2, 3], None, {'a': 4}]
    failed = failures(records)
    assert len(failed) == 1 and failed[0]['seed'] == 'seed002'
    assert failed[0]['error'].startswith('JSONDecodeError')
    assert first.timing['ran'] == 4 and first.timing['skipped'] == 0
    files = sorted((tmp_path / 'runs').glob('*.json'))
    assert len(files) == 4
    files[1].unlink()
    again = Campaign('toy', tmp_path, workers=0, progress=False)
    untimed = [{k: v for k, v in r.items() if k != 'timing'} for r in records]
    assert [{k: v for k, v in r.items() if k != 'timing'} for r in again.run(runs)] == untimed
    assert again.timing['ran'] == 1 and again.timing['skipped'] == 3


def test_a_bad_worker_count_and_an_absent_scheduler_are_refused_in_one_line(tmp_path):
    result = subprocess.run([str(BIN / 'space-id'), *CALIBRATION, '--workers', '-1',
                             '--out', str(tmp_path / 'a')], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip() == 'space-id: error: --workers: must be >= 0 (got -1)'
    quick = {**os.environ, 'DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT': '2s'}
    result = subprocess.run([str(BIN / 'space-id'), *CALIBRATION, '--scheduler',
                             'tcp://127.0.0.1:9', '--out', str(tmp_path / 'b')],
                            capture_output=True, text=True, timeout=180, env=quick)
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith('space-id: error: --scheduler: no Dask scheduler at '
                                    'tcp://127.0.0.1:9')
    assert len(result.stderr.strip().splitlines()) == 1


def _campaign(out: Path, *where: str, env: dict | None = None) -> dict:
    result = subprocess.run([str(BIN / 'space-id'), *CALIBRATION, '--out', str(out), *where],
                            capture_output=True, text=True, timeout=900, env=env)
    assert result.returncode == 0, result.stderr[-2000:]
    return json.loads(result.stdout)


def _merged(report: dict) -> dict:
    return {k: v for k, v in report.items() if k != 'timing'}


class _DaskCluster:
    """`dask scheduler` and two `dask worker` processes (no nanny: a killed worker stays
    dead) on localhost."""

    def __init__(self, folder: Path) -> None:
        self.file = folder / 'scheduler.json'
        common = {'stdout': subprocess.DEVNULL, 'stderr': subprocess.DEVNULL,
                  'start_new_session': True}
        self.scheduler = subprocess.Popen(
            [str(BIN / 'dask'), 'scheduler', '--host', '127.0.0.1', '--port', '0',
             '--no-dashboard', '--scheduler-file', str(self.file)], **common)
        deadline = time.monotonic() + 120
        while not self.file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert self.file.exists(), 'the scheduler did not start'
        self.address = json.loads(self.file.read_text())['address']
        env = {**os.environ, 'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1'}
        self.workers = [subprocess.Popen(
            [str(BIN / 'dask'), 'worker', self.address, '--nthreads', '1', '--no-nanny',
             '--no-dashboard', '--name', f'w{i}'], env=env, **common) for i in range(2)]
        from distributed import Client

        with Client(self.address, timeout='60s') as client:
            client.wait_for_workers(2, timeout=120)

    def close(self) -> None:
        for proc in (*self.workers, self.scheduler):
            if proc.poll() is None:
                proc.kill()
            proc.wait()


@pytest.mark.slow
def test_the_same_runs_merge_to_the_same_report_serially_locally_and_on_a_scheduler(
        tmp_path):
    serial = _campaign(tmp_path / 'serial', '--workers', '0')
    assert serial['timing']['where'] == 'this process' and serial['timing']['ran'] == 6
    assert len(serial['cases']) == 6 and serial['failures'] == []
    local = _campaign(tmp_path / 'local', '--workers', '2')
    assert local['timing']['where'] == 'LocalCluster of 2 workers'
    assert _merged(local) == _merged(serial)
    cluster = _DaskCluster(tmp_path)
    try:
        remote = _campaign(tmp_path / 'remote', '--scheduler', cluster.address)
        assert remote['timing']['where'] == f'scheduler {cluster.address}'
        assert _merged(remote) == _merged(serial)
        # a worker killed while runs are under way: its runs retried on the other
        out = tmp_path / 'killed'
        proc = subprocess.Popen([str(BIN / 'space-id'), *CALIBRATION, '--out', str(out),
                                 '--scheduler', cluster.address], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 600
        while not list((out / 'runs').glob('*.json')) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, 'the campaign ended before a worker could be killed'
        cluster.workers[0].send_signal(signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=900)
        assert proc.returncode == 0, stderr[-2000:]
        killed = json.loads(stdout)
        assert _merged(killed) == _merged(serial)
        assert len(list((out / 'runs').glob('*.json'))) == 6
    finally:
        cluster.close()


@pytest.mark.slow
def test_an_interrupted_campaign_started_again_runs_only_the_missing_runs(tmp_path):
    out = tmp_path / 'interrupted'
    # SIGINT at its default in the child: a pytest-xdist worker ignores it, and an ignored
    # signal stays ignored across exec (the campaign would run on to the end)
    proc = subprocess.Popen([str(BIN / 'space-id'), *CALIBRATION, '--out', str(out),
                             '--workers', '0'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 600
    while len(list((out / 'runs').glob('*.json'))) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr[-2000:]
    done = len(list((out / 'runs').glob('*.json')))
    assert 2 <= done < 6
    again = _campaign(out, '--workers', '0')
    assert again['timing']['ran'] == 6 - done and again['timing']['skipped'] == done
    whole = _campaign(tmp_path / 'whole', '--workers', '0')
    assert _merged(again) == _merged(whole)


def test_a_calibration_run_that_raises_is_shown_in_the_report_with_its_seed(tmp_path):
    from space_id_experiments.identification import format_calibration, run_calibration

    campaign = Campaign('calibration', tmp_path, workers=0, progress=False)
    # a sensor set no scenario knows: each run raises in its task, the campaign goes on
    report = run_calibration(campaign, seeds=2, duration=1.0, targets=('target_a',),
                             sensors='bogus', source_sets=('fused',))
    assert [f['seed'] for f in report['failures']] == ['seed001', 'seed002']
    assert all('bogus' in f['error'] for f in report['failures'])
    assert report['summary']['target_a']['runs'] == 0
    text = format_calibration(report)
    assert 'run failed: experiment calibration, target target_a, noise nominal, sensors ' \
        'bogus, seed seed001' in text
