"""Sweeps on Dask: a table through a local cluster gives what serial runs give, a bad row is
reported while the others finish, a rerun comes from the cache, a killed worker's task is
retried, and nothing listens beyond the loopback interface."""
import os
import signal
import threading
import time

import pandas as pd
import pytest
from netwatch import is_loopback, listening_addresses, socket_inodes_of_pid

from comparisons import measures as M
from comparisons.sweep import local_client, read_table, sweep
from linmodel import Scene, simulate

TABLE = "L,mu,theta_end,dtheta\n10,0.3,5,1e-3\n10,0.5,5,1e-3\n10,0.8,5,1e-3\n"


@pytest.fixture(scope="module")
def client():
    c = local_client(workers=2)
    yield c
    cluster = c.cluster
    c.close()
    cluster.close()


def _serial(mu):
    r = simulate(Scene(L=10, mu=mu), theta_end=5, dtheta=1e-3, snapshots=[5.0])
    f = r.state(5.0)
    d = f.Psi - r.Psi0
    return dict(onset_theta=r.onset_theta_exact, total_slip=M.total_slip(d, r.scene), n_slipped=int(M.slipped_set(d, r.scene).sum()))


def _own(df, row, measure):
    sel = df[(df["row"] == row) & (df["measure"] == measure)]
    return float(sel["value_a"].iloc[0])


def test_a_sweep_on_two_workers_gives_the_serial_results_and_reruns_from_the_cache(client, tmp_path):
    (tmp_path / "t.csv").write_text(TABLE)
    df = sweep(tmp_path / "t.csv", tmp_path / "out", client=client, progress=False)
    assert sorted(df["row"].unique()) == [1, 2, 3] and df["error"].isna().all()
    for row, mu in ((1, 0.3), (2, 0.5), (3, 0.8)):
        ref = _serial(mu)
        for k, v in ref.items():
            assert _own(df, row, k) == v, (row, k)  # exactly: the same code on the same numbers
    assert (tmp_path / "out" / "results.csv").exists() and (tmp_path / "out" / "trend_mu.png").exists()
    assert "Against mu" in (tmp_path / "out" / "summary.md").read_text()
    assert not df["cached"].any()
    again = sweep(tmp_path / "t.csv", tmp_path / "out", client=client, progress=False)
    assert again["cached"].all()
    pd.testing.assert_frame_equal(again.drop(columns="cached"), df.drop(columns="cached"))


def test_a_bad_row_is_reported_and_the_others_finish(client, tmp_path):
    (tmp_path / "t.csv").write_text(TABLE + "10,0.5,5,-1\n10,abc,5,1e-3\n10,0.5,5,1e-3,extra\n1,0.5,5,1e-3\n")
    df = sweep(tmp_path / "t.csv", tmp_path / "out", client=client, progress=False)
    errors = df[df["error"].notna()].set_index("row")["error"]
    assert set(errors.index) == {4, 5, 7}
    assert "dtheta must be > 0" in errors[4] and "column mu" in errors[5] and "L must be" in errors[7]
    assert df[df["row"].isin([1, 2, 3, 6])]["error"].isna().all()
    assert "Failed rows" in (tmp_path / "out" / "summary.md").read_text()


def test_yade_batch_tables_read_too(tmp_path):
    (tmp_path / "t.txt").write_text("# a yade-batch table\nL mu description\n10 0.4 first\n12 0.6 second\n")
    rows = read_table(tmp_path / "t.txt")
    assert [(r["L"], r["mu"]) for r in rows] == [(10, 0.4), (12, 0.6)] and rows[0]["engines"] == "none"


def test_a_killed_worker_is_replaced_and_its_task_retried(tmp_path):
    c = local_client(workers=2)
    try:
        (tmp_path / "t.csv").write_text("L,mu,theta_end,dtheta\n24,0.5,8,2e-4\n24,0.4,8,2e-4\n")
        killed = []

        def kill_a_busy_worker():
            for _ in range(400):
                busy = [w for w, info in c.processing().items() if info]
                if busy:
                    pid = c.run(os.getpid, workers=[busy[0]])[busy[0]]
                    time.sleep(0.5)
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    return
                time.sleep(0.05)

        t = threading.Thread(target=kill_a_busy_worker)
        t.start()
        df = sweep(tmp_path / "t.csv", tmp_path / "out", client=c, progress=False)
        t.join()
        assert killed, "no worker was killed: the test would prove nothing"
        assert df["error"].isna().all() and sorted(df["row"].unique()) == [1, 2]
    finally:
        cluster = c.cluster
        c.close()
        cluster.close()


def test_the_local_cluster_listens_on_loopback_only(tmp_path):
    c = local_client(workers=2)
    try:
        pids = set(c.run(os.getpid).values()) | {os.getpid()}
        time.sleep(0.5)
        listen = listening_addresses()
        ours = {ino for pid in pids for ino in socket_inodes_of_pid(pid)} & set(listen)
        assert ours, "no listening socket of the cluster was seen: the check would be vacuous"
        outside = [listen[i] for i in ours if not is_loopback(listen[i][0])]
        assert not outside, outside
    finally:
        cluster = c.cluster
        c.close()
        cluster.close()
