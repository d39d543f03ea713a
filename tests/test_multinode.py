"""Multi-node training on loopback: real ``torchrun`` processes on the CPU (gloo), ``python -m stages.detector``.

Two "nodes" (``--nnodes 2 --nproc_per_node 1``, a c10d rendezvous on 127.0.0.1), each in its own project folder as
two machines with their own disks would be, train the tiny shard tree of tests/shard_tree.py and must give exactly
the checkpoint of one node with two ranks (``--standalone --nproc_per_node 2``); a node that dies fails the run
within ``train.dist_timeout_s``; an interrupted two-node run resumes once every node holds the checkpoint (rank 0
writes it on its own node only: a shared or copied ``results/checkpoints/<variant>/seed<seed>``), and gives the uninterrupted
run's weights. docs/MULTINODE.md has the commands.

OMP_NUM_THREADS=1 on every process: the thread count changes the rounding (models.device.set_cpu_threads
honours it), and two "nodes" on one machine must not each take all its cores.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from pipeline.shards.writer import ShardOptions, shard_dataset
from tests.shard_tree import make_tree
from tests.stage_cmds import dvc_argv

pytestmark = pytest.mark.slow   # each torchrun launch costs 10-25 s of start-up and training on 2 shared cores

ROOT = Path(__file__).resolve().parents[1]
VARIANT = "2d_only"
CKPT = Path("results/checkpoints") / VARIANT / "seed0" / "last.pt"
DIST_TIMEOUT_S = 20.0
# 15 train frames, 4 iterations of 4 an epoch; 3 epochs leave an interruption after epoch 1 time to land
TRAIN = {"input_size": 64, "crop": None, "epochs": 3, "batch": 4, "warmup_epochs": 0.5, "no_aug_epochs": 1, "workers": 0,
         "device": "cpu", "val_split": None, "dist_timeout_s": DIST_TIMEOUT_S}
RUN_TIMEOUT_S = 240     # any one launch; a hang fails the test instead of the CI job


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    """A project folder's inputs, built once: data/shards, data/curated, a tiny params.yaml with one variant."""
    root = tmp_path_factory.mktemp("multinode")
    made = make_tree(root / "src")
    proj = root / "template"
    shard_dataset(made["curated"], made["raw"], proj / "data" / "shards",
                  ShardOptions(samples_per_shard=4, bytes_per_shard=10**9, parquet_row_group_size=3))
    shutil.copytree(made["curated"], proj / "data" / "curated")
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["train"] = {**params["train"], **TRAIN}
    params["variants"] = {VARIANT: params["variants"][VARIANT]}
    params["depth_variants"] = []
    (proj / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    return proj


def _node(tree: Path, where: Path) -> Path:
    """One machine's copy of the project inputs."""
    shutil.copytree(tree, where)
    return where


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _torchrun(cwd: Path, *launcher: str) -> subprocess.Popen:
    """``torchrun <launcher> -m stages.detector <detector@0's arguments in dvc.yaml>`` in ``cwd``; stdout and stderr
    to ``cwd/run.log``."""
    scratch = cwd / "tmp"   # torchrun's own temporary files (torchelastic_*, error files) stay in the test's folder
    scratch.mkdir(exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT), "TMPDIR": str(scratch)}
    log = open(cwd / "run.log", "ab")
    try:
        return subprocess.Popen([sys.executable, "-m", "torch.distributed.run", *launcher, "-m", "stages.detector",
                                 *dvc_argv("detector@0")], cwd=cwd, env=env, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
    finally:
        log.close()


def _two_nodes(nodes: list[Path], rdzv_id: str) -> list[subprocess.Popen]:
    """Node 0 hosts the rendezvous store, as the machine named by --rdzv_endpoint does (on loopback both names
    match, so it is said explicitly). No --node_rank: the c10d rendezvous assigns the ranks (torchrun ignores it)."""
    port = _free_port()
    return [_torchrun(node, "--nnodes", "2", "--nproc_per_node", "1", "--rdzv_backend", "c10d",
                      "--rdzv_endpoint", f"127.0.0.1:{port}", "--rdzv_id", rdzv_id, "--rdzv_conf", f"is_host={i == 0}")
            for i, node in enumerate(nodes)]


def _wait(procs: list[subprocess.Popen], timeout: float = RUN_TIMEOUT_S) -> list[int]:
    deadline = time.monotonic() + timeout
    try:
        return [p.wait(timeout=max(0.1, deadline - time.monotonic())) for p in procs]
    except subprocess.TimeoutExpired:
        for p in procs:
            _kill_node(p)
        raise


def _descendants(pid: int) -> list[int]:
    """The processes under ``pid`` (torchrun starts its workers in sessions of their own: killpg misses them)."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            children = [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
        for child in children:
            found += [child, *_descendants(child)]
    return found


def _signal_node(proc: subprocess.Popen, sig: int) -> None:
    """The whole "machine": its torchrun agent and every worker under it, at once."""
    for pid in [proc.pid, *_descendants(proc.pid)]:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


def _kill_node(proc: subprocess.Popen) -> None:
    """SIGKILL: nothing cleans up (a frozen node dies too)."""
    _signal_node(proc, signal.SIGKILL)
    proc.wait(timeout=30)


def _log(node: Path) -> str:
    return (node / "run.log").read_text(errors="replace")


def _wait_for_checkpoint(nodes: list[Path], procs: list[subprocess.Popen], timeout: float = RUN_TIMEOUT_S) -> Path:
    """The node folder where rank 0 has written its first checkpoint (polled often: an epoch takes about 1 s)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for node in nodes:
            if (node / CKPT).exists():
                return node
        if any(p.poll() is not None for p in procs):
            raise AssertionError("a node ended before the first checkpoint:\n" + "\n".join(_log(n) for n in nodes))
        time.sleep(0.02)
    raise AssertionError(f"no checkpoint after {timeout} s")


def _checkpoint(node: Path) -> dict:
    return torch.load(node / CKPT, map_location="cpu", weights_only=True)


def _assert_same_weights(a: dict, b: dict) -> int:
    """Model and EMA weights identical tensor by tensor; returns how many tensors were compared."""
    n = 0
    for part in ("model", "ema"):
        assert a[part].keys() == b[part].keys()
        for k in a[part]:
            assert torch.equal(a[part][k], b[part][k]), f"{part}.{k}: max abs diff " \
                f"{float((a[part][k].double() - b[part][k].double()).abs().max())}"
            n += 1
    return n


@pytest.fixture(scope="module")
def one_node(tree, tmp_path_factory) -> dict:
    """The reference: one node, two ranks, uninterrupted."""
    node = _node(tree, tmp_path_factory.mktemp("standalone") / "node")
    assert _wait([_torchrun(node, "--standalone", "--nproc_per_node", "2")]) == [0], _log(node)
    return _checkpoint(node)


def test_two_nodes_train_the_checkpoint_of_one_node_with_two_ranks(tree, one_node, tmp_path):
    nodes = [_node(tree, tmp_path / f"node{i}") for i in range(2)]
    codes = _wait(_two_nodes(nodes, "same"))
    assert codes == [0, 0], "\n".join(_log(n) for n in nodes)
    written = [n for n in nodes if (n / CKPT).exists()]
    assert len(written) == 1                                   # only rank 0 writes, on its own node
    ckpt = _checkpoint(written[0])
    assert ckpt["epoch"] == TRAIN["epochs"] and ckpt["fingerprint"]["world_size"] == 2
    summary = json.loads((written[0] / CKPT.parent / "train_summary.json").read_text())
    assert summary["world_size"] == 2 and summary["epochs_done"] == TRAIN["epochs"]
    assert _assert_same_weights(ckpt, one_node) == 2 * 462
    assert "detector@0: seed 0: 3 epoch(s)" in _log(written[0])


@pytest.mark.parametrize("how", ["killed", "frozen"])
def test_a_node_that_dies_fails_the_run_within_the_collective_timeout(tree, tmp_path, how):
    """Killed: its sockets close and the survivor fails at once. Frozen (SIGSTOP: a hung machine, its sockets
    open): the survivor's collective gives up after train.dist_timeout_s."""
    nodes = [_node(tree, tmp_path / f"node{i}") for i in range(2)]
    procs = _two_nodes(nodes, how)
    _wait_for_checkpoint(nodes, procs)                         # training under way on both
    t0 = time.monotonic()
    _signal_node(procs[1], signal.SIGKILL if how == "killed" else signal.SIGSTOP)
    rank_failed = None
    try:
        while procs[0].poll() is None and time.monotonic() - t0 < DIST_TIMEOUT_S + 90:
            if rank_failed is None and "/2: error:" in _log(nodes[0]):
                rank_failed = time.monotonic() - t0
            time.sleep(0.1)
        took = time.monotonic() - t0
    finally:
        _kill_node(procs[1])
        if procs[0].poll() is None:
            _kill_node(procs[0])
    log = _log(nodes[0])
    print(f"{how} node: the surviving rank failed after {rank_failed or took:.1f} s, its torchrun exited "
          f"{procs[0].returncode} after {took:.1f} s (train.dist_timeout_s {DIST_TIMEOUT_S:.0f})")
    assert procs[0].returncode != 0, log
    assert took < DIST_TIMEOUT_S + 15, (took, log)             # failed, not hung: torchrun's shutdown included
    # the surviving rank says which it is and why, in one line (after its progress bar's last update)
    errors = re.findall(r"rank \d/2: error: .*", log)
    assert len(errors) == 1, log
    assert ("Connection closed by peer" if how == "killed" else "Timed out waiting 20000ms") in errors[0], errors


def test_an_interrupted_two_node_run_resumes_to_the_uninterrupted_checkpoint(tree, one_node, tmp_path):
    nodes = [_node(tree, tmp_path / f"node{i}") for i in range(2)]
    procs = _two_nodes(nodes, "part1")
    writer = _wait_for_checkpoint(nodes, procs)
    for p in procs:                                            # the job is stopped (a scheduler's SIGTERM)
        p.send_signal(signal.SIGTERM)
    assert all(code != 0 for code in _wait(procs))
    done = _checkpoint(writer)["epoch"]
    assert 1 <= done < TRAIN["epochs"], done                   # an interrupted run (else nothing is tested)

    # rank 0 wrote on its node only; resumed so, the ranks would start at different epochs: refused, nothing run
    others = [n for n in nodes if n != writer]
    codes = _wait(_two_nodes(nodes, "unshared"))
    assert codes[0] != 0 and codes[1] != 0
    refusal = re.findall(r"detector@0 \(rank \d/2\): error: rank \d: the ranks resume .* at different epochs "
                         r"\(this one: 0\); every node needs rank 0's checkpoint.*", _log(others[0]))
    assert len(refusal) == 1, _log(others[0])                  # one line, not a traceback
    assert _checkpoint(writer)["epoch"] == done

    # with the checkpoint on every node (shared or copied), it resumes, and exactly
    for n in others:
        (n / CKPT).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(writer / CKPT, n / CKPT)
    codes = _wait(_two_nodes(nodes, "resumed"))
    assert codes == [0, 0], "\n".join(_log(n) for n in nodes)
    finished = [n for n in nodes if _checkpoint(n)["epoch"] == TRAIN["epochs"]]
    assert len(finished) == 1 and f"after epoch {done}/{TRAIN['epochs']}" in _log(finished[0])
    assert _assert_same_weights(_checkpoint(finished[0]), one_node) == 2 * 462
