"""Fault test of the scaled stack (issue 17): 3 replicas behind nginx, faults under load.

A bounded load of 1K-strand POST /reconstruct from 8 clients goes through the load
balancer. Mid-run one replica is killed (SIGKILL) and, 2 s later, another is stopped with
SIGTERM; both are started again, and the load goes on until they serve again. Checked:

- every request gets 200, or 503 with Retry-After; none fails in transport, none takes
  longer than the request deadline (HAIRNET_REQUEST_TIMEOUT_S); a request whose
  keep-alive connection nginx closed before reading it (nginx's reload does that to idle
  connections) is sent once more, as a client may, and counts by its second answer, while
  one that nginx had read (its access log) and then broke is lost;
- the requests cut off by the SIGKILL were retried by the load balancer (nginx's log of
  upstream attempts, joined on X-Request-Id);
- the SIGTERM'd replica answered every request it had begun before the signal (none of its
  attempts begun before the SIGTERM ended in a broken connection), exited cleanly within
  its drain timeout and never cancelled a request;
- after the faults all three replicas serve again.

It prints the counts and p50/p99 before, during and after the faults, and exits 1 when a
check fails.

    python .ci/scale_fault.py --host        # replicas = `python -m service` on loopback
                                            # ports, nginx = Debian's, same docker/nginx.conf
    python .ci/scale_fault.py --compose --lb-url http://127.0.0.1:8080 --replicas A,B,C
                                            # the compose `scale` stack (.ci/scale-fault.sh)
    python .ci/scale_fault.py --memory      # one replica: RSS at 1K and 30K strands
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
DEADLINE_S = float(os.environ.get("HAIRNET_REQUEST_TIMEOUT_S", "30"))
DRAIN_S = float(os.environ.get("HAIRNET_DRAIN_TIMEOUT_S", "30"))


def log(*args) -> None:
    print("[scale-fault]", *args, flush=True)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def orientation_png() -> bytes:
    """A plausible orientation image (SPEC §5), so no photo preprocessing runs."""
    import cv2
    import numpy as np

    from hairnet import orientation

    label = np.zeros((256, 256), np.float32)
    label[120:, 70:186] = 0.5
    label[40:150, 50:206] = 1.0
    image = orientation.encode(np.full((256, 256), 1.2, np.float32), label)
    ok, buf = cv2.imencode(".png", orientation.to_bgr8(image))
    assert ok
    return buf.tobytes()


def percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    values = sorted(values)
    return values[min(len(values) - 1, int(q * len(values)))]


def metric(text: str, name: str) -> float:
    m = re.search(rf"^{name} ([0-9.eE+-]+)$", text, re.M)
    return float(m.group(1)) if m else float("nan")


# ----------------------------------------------------------------------------- replicas
class HostReplica:
    """`python -m service` on 127.0.0.1:PORT."""

    def __init__(self, name: str, env: dict[str, str], workdir: Path) -> None:
        self.name, self.port, self.env, self.workdir = name, free_port(), env, workdir
        self.proc: subprocess.Popen | None = None
        self.logs: list[Path] = []

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def start(self) -> None:
        path = self.workdir / f"{self.name}-{len(self.logs)}.log"
        self.logs.append(path)
        env = {**os.environ, **self.env, "HAIRNET_HOST": "127.0.0.1"}
        env["HAIRNET_PORT"] = str(self.port)
        with open(path, "wb") as out:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "service"], cwd=ROOT, env=env, stdout=out, stderr=out
            )

    def signal(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def wait_exit(self, timeout: float) -> int | None:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def ready(self) -> bool:
        if self.proc is None or self.proc.poll() is not None:
            return False
        try:
            return httpx.get(f"http://{self.address}/readyz", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    def metrics(self) -> str:
        return httpx.get(f"http://{self.address}/metrics", timeout=2).text

    def log_text(self) -> str:
        return self.logs[-1].read_text(errors="replace")

    def rss_mb(self) -> tuple[float, float]:
        status = Path(f"/proc/{self.proc.pid}/status").read_text()
        rss = int(re.search(r"VmRSS:\s+(\d+)", status).group(1)) / 1024
        hwm = int(re.search(r"VmHWM:\s+(\d+)", status).group(1)) / 1024
        return rss, hwm

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            if self.wait_exit(DRAIN_S + 10) is None:
                self.proc.kill()
                self.proc.wait(5)


def podman(*args: str, check: bool = True, timeout: float = 120) -> str:
    done = subprocess.run(
        ["podman", *args], capture_output=True, text=True, timeout=timeout, check=False
    )
    if check and done.returncode != 0:
        raise RuntimeError(f"podman {' '.join(args)}: {done.stderr.strip()}")
    return done.stdout.strip()


class PodmanReplica:
    """A container of the compose `scale` stack; reached on its bridge address."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.stopper: subprocess.Popen | None = None
        self._log_since = "1970-01-01T00:00:00Z"

    @property
    def address(self) -> str:
        ip = podman(
            "inspect", "-f", "{{range .NetworkSettings.Networks}}{{.IPAddress}} {{end}}", self.name
        ).split()
        return f"{ip[0]}:8000" if ip else "?"

    def start(self) -> None:
        if podman("inspect", "-f", "{{.State.Running}}", self.name) != "true":
            podman("start", self.name)

    def signal(self, sig: int) -> None:
        self._log_since = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - 600))
        if sig == signal.SIGKILL:  # a crash: the main process dies, the restart policy acts
            os.kill(int(podman("inspect", "-f", "{{.State.Pid}}", self.name)), signal.SIGKILL)
        else:  # a planned stop, as `podman-compose stop` or a rollout does it
            self.stopper = subprocess.Popen(
                ["podman", "stop", "-t", str(int(DRAIN_S + 10)), self.name],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )

    def wait_exit(self, timeout: float) -> int | None:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if podman("inspect", "-f", "{{.State.Running}}", self.name) != "true":
                return int(podman("inspect", "-f", "{{.State.ExitCode}}", self.name))
            time.sleep(0.2)
        return None

    def ready(self) -> bool:
        try:
            return httpx.get(f"http://{self.address}/readyz", timeout=2).status_code == 200
        except (httpx.HTTPError, RuntimeError):
            return False

    def metrics(self) -> str:
        return httpx.get(f"http://{self.address}/metrics", timeout=2).text

    def log_text(self) -> str:
        done = subprocess.run(
            ["podman", "logs", self.name], capture_output=True, text=True, check=False
        )
        return done.stdout + done.stderr

    def memory(self) -> str:
        return podman("stats", "--no-stream", "--format", "{{.MemUsage}}", self.name, check=False)

    def stop(self) -> None:  # the compose file's `down` stops the stack
        pass


# ----------------------------------------------------------------------------- nginx
def host_nginx(workdir: Path, upstreams: list[str], port: int) -> subprocess.Popen:
    """Debian's nginx running docker/nginx.conf with the replicas on loopback ports."""
    text = (ROOT / "docker" / "nginx.conf").read_text()
    lines, done = [], False
    for line in text.splitlines():
        if line.rstrip().endswith("# replicas"):
            if not done:
                indent = line[: len(line) - len(line.lstrip())]
                lines += [f"{indent}server {u} max_fails=1 fail_timeout=5s;" for u in upstreams]
                done = True
            continue
        if line.strip() == "listen 8080;":
            line = line.replace("8080", f"127.0.0.1:{port}")
        lines.append(line)
    conf = workdir / "nginx.conf"
    conf.write_text("\n".join(lines) + "\n")
    nginx = shutil.which("nginx") or "/usr/sbin/nginx"
    prefix = f"{workdir}/"
    subprocess.run([nginx, "-t", "-q", "-p", prefix, "-c", str(conf)], check=True)
    with open(workdir / "access.log", "wb") as out, open(workdir / "error.log", "wb") as err:
        return subprocess.Popen(
            [nginx, "-p", prefix, "-c", str(conf), "-g", "daemon off;"], stdout=out, stderr=err
        )


# ----------------------------------------------------------------------------- load
@dataclass
class Result:
    id: str
    phase: str
    t0: float  # wall clock (nginx logs wall clock)
    latency: float
    status: int | str  # an HTTP status, or the transport error's name
    retry_after: str | None = None
    strands: str | None = None
    # set when the first attempt's connection was closed before any answer and the request
    # was sent again (id = first_id + "-again"): the first attempt's id and error
    first_id: str | None = None
    first_error: str | None = None


@dataclass
class Load:
    url: str
    png: bytes
    clients: int = 8
    strands: int = 1000
    max_requests: int = 20_000
    phase: str = "warm-up"
    stop: threading.Event = field(default_factory=threading.Event)
    results: list[Result] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def one(self, client: httpx.Client, rid: str) -> Result:
        """One request; sent once more when its connection closed before any answer.

        nginx closes its idle keep-alive connections when it reloads (on a replica's new
        address); a request written onto one as it closes is never read. HTTP lets a client
        send such a request again when it knows it is safe (RFC 9110 §9.2.2), and both
        POSTs are (docs/SERVICE.md). Whether nginx really never read it is checked on its
        access log afterwards (`fault_test`).
        """
        result = self.attempt(client, rid)
        if result.status in ("RemoteProtocolError", "ReadError", "WriteError"):
            again = self.attempt(client, rid + "-again")
            again.phase, again.t0 = result.phase, result.t0
            again.latency = time.time() - result.t0
            again.first_id, again.first_error = rid, result.status
            return again
        return result

    def attempt(self, client: httpx.Client, rid: str) -> Result:
        phase, t0 = self.phase, time.time()
        try:
            r = client.post(
                self.url + "/reconstruct",
                files={"image": ("orientation.png", self.png, "image/png")},
                data={"input": "orientation", "strands": str(self.strands), "format": "data"},
                headers={"X-Request-Id": rid},
            )
            return Result(
                rid,
                phase,
                t0,
                time.time() - t0,
                r.status_code,
                r.headers.get("retry-after"),
                r.headers.get("x-strand-count"),
            )
        except httpx.HTTPError as e:
            return Result(rid, phase, t0, time.time() - t0, type(e).__name__)

    def client_loop(self, k: int) -> None:
        # the client's own timeout lies past the deadline: a hang shows as a latency above
        # it (a failure), not as a request waiting forever
        with httpx.Client(timeout=DEADLINE_S + 15) as client:
            n = 0
            while not self.stop.is_set():
                with self.lock:
                    if len(self.results) >= self.max_requests:
                        return
                n += 1
                result = self.one(client, f"c{k}-{n}")
                with self.lock:
                    self.results.append(result)
                if result.status == 503:  # as a client should: back off as told
                    time.sleep(min(float(result.retry_after or 1), 2.0))

    def run_in_background(self) -> ThreadPoolExecutor:
        pool = ThreadPoolExecutor(self.clients)
        self.futures = [pool.submit(self.client_loop, k) for k in range(self.clients)]
        return pool

    def finish(self, pool: ThreadPoolExecutor) -> None:
        self.stop.set()
        for f in self.futures:
            f.result()
        pool.shutdown()


def phase_table(results: list[Result]) -> tuple[list[str], dict]:
    rows, totals = [], {"other": 0, "error": 0, "no_retry_after": 0, "hang": 0, "bad_count": 0}
    rows.append(
        f"{'phase':<8} {'requests':>8} {'200':>6} {'503+RA':>6} {'other':>6} {'errors':>6} "
        f"{'hangs':>6} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8}"
    )
    for phase in ("before", "during", "after"):
        rs = [r for r in results if r.phase == phase]
        ok = [r for r in rs if r.status == 200]
        ra = [r for r in rs if r.status == 503 and r.retry_after]
        no_ra = [r for r in rs if r.status == 503 and not r.retry_after]
        other = [r for r in rs if isinstance(r.status, int) and r.status not in (200, 503)]
        errors = [r for r in rs if isinstance(r.status, str)]
        hangs = [r for r in rs if r.latency > DEADLINE_S]
        bad_count = [r for r in ok if r.strands != "1000"]
        lat = [1000 * r.latency for r in rs]
        rows.append(
            f"{phase:<8} {len(rs):>8} {len(ok):>6} {len(ra):>6} {len(other) + len(no_ra):>6} "
            f"{len(errors):>6} {len(hangs):>6} {percentile(lat, 0.5):>8.0f} "
            f"{percentile(lat, 0.99):>8.0f} {max(lat, default=0):>8.0f}"
        )
        totals["other"] += len(other)
        totals["no_retry_after"] += len(no_ra)
        totals["error"] += len(errors)
        totals["hang"] += len(hangs)
        totals["bad_count"] += len(bad_count)
        for r in (other + no_ra + errors + hangs)[:5]:
            rows.append(f"    ! {r}")
    return rows, totals


def attempts(entry: dict) -> list[tuple[str, str, float, bool]]:
    """(address, status, seconds, connected) of every upstream attempt of one log line.

    `connected` is False when no connection was made (refused: connect time "-").
    """
    keys = ("up", "up_status", "up_rt", "up_ct")
    split = [re.split(r"\s*[,:]\s+", entry[k]) if entry[k] else [] for k in keys]
    out = []
    for addr, status, rt, ct in zip(*split, strict=False):
        try:
            seconds = float(rt)
        except ValueError:
            seconds = 0.0
        out.append((addr, status, seconds, ct != "-"))
    return out


def read_access_log(text: str) -> dict[str, dict]:
    by_id = {}
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("{") and '"id"' in line:
            try:
                entry = json.loads(line)
            except json.JSONDecodeError:
                continue
            by_id[entry["id"]] = entry
    return by_id


# ----------------------------------------------------------------------------- the test
def fault_test(replicas, lb_url: str, access_log, args) -> int:
    png = orientation_png()
    t_end = time.monotonic() + args.max_seconds
    log(f"waiting for {len(replicas)} replicas and the load balancer at {lb_url}")
    while not all(r.ready() for r in replicas):
        if time.monotonic() > t_end:
            log("replicas not ready in time")
            return 1
        time.sleep(0.5)
    addresses = {r.address: r.name for r in replicas}
    log("replicas:", ", ".join(f"{n} = {a}" for a, n in addresses.items()))

    load = Load(lb_url, png, clients=args.clients, max_requests=args.max_requests)
    pool = load.run_in_background()
    failures: list[str] = []
    facts: dict[str, object] = {}
    try:
        time.sleep(3)  # warm-up: connections opened, caches hot; not counted
        load.phase = "before"
        time.sleep(args.before_s)

        a, b = replicas[1], replicas[2]
        load.phase = "during"
        t_kill = time.time()
        log(f"SIGKILL {a.name} ({a.address})")
        a.signal(signal.SIGKILL)
        time.sleep(2)
        text = b.metrics()
        in_flight_b = metric(text, "hairnet_in_flight") - 1  # less this scrape
        t_term = time.time()
        log(f"SIGTERM {b.name} ({b.address}): {in_flight_b:.0f} requests in flight there")
        b.signal(signal.SIGTERM)
        code_b = b.wait_exit(DRAIN_S + 10)
        drain_s = time.time() - t_term
        log(f"{b.name} exited with {code_b} after {drain_s:.1f} s")
        facts.update(
            t_kill=t_kill,
            t_term=t_term,
            t_exit=time.time(),
            in_flight_b=in_flight_b,
            drain_s=drain_s,
        )
        if code_b not in (0, -15, 143):
            failures.append(f"{b.name} did not exit cleanly after SIGTERM (exit {code_b})")
        cancelled = re.findall(r".*(?:Cancel \d+ running task|timeout graceful).*", b.log_text())
        if cancelled:
            failures.append(f"{b.name} cancelled requests on its drain: {cancelled[0]}")

        code_a = a.wait_exit(5)
        state = "restarted by its restart policy" if code_a is None else f"exit {code_a}"
        log(f"{a.name}: {state}; starting both again")
        time.sleep(args.down_s)  # a while with one replica serving
        for r in (a, b):
            if not r.ready():
                r.start()
        while not (a.ready() and b.ready()):
            if time.monotonic() > t_end:
                failures.append("the stopped replicas did not serve again in time")
                break
            time.sleep(0.5)
        t_back = time.time()
        log(f"both ready again {t_back - t_kill:.1f} s after the SIGKILL")
        addresses.update({r.address: r.name for r in replicas})
        time.sleep(6)  # nginx's fail_timeout (5 s) passes: it tries them again
        load.phase = "after"
        time.sleep(args.after_s)
    finally:
        load.finish(pool)

    results = load.results
    rows, totals = phase_table(results)
    log(f"{len(results)} requests (1K strands, {args.clients} clients) through {lb_url}")
    for row in rows:
        print("    " + row, flush=True)

    # the load balancer's view: every upstream attempt of every request
    time.sleep(0.5)
    logged = read_access_log(access_log())
    missing = [r.id for r in results if r.id not in logged and isinstance(r.status, int)]
    # a first attempt that nginx logged was read by it, then broken: lost
    sent_again = [r for r in results if r.first_id]
    broken_read = [r for r in sent_again if r.first_id in logged]
    log(
        f"connections closed before any answer, the request sent again: {len(sent_again)} "
        f"({', '.join(sorted({r.first_error for r in sent_again})) or 'none'}); of their first "
        f"attempts nginx had read {len(broken_read)} (a reload closes idle keep-alive "
        f"connections unread)"
    )
    t_kill, t_term, t_exit = facts["t_kill"], facts["t_term"], facts["t_exit"]
    retried = 0
    at_a = {"cut off": 0, "refused": 0}  # the SIGKILL'd replica, from its kill on
    at_b = {"200": 0, "503": 0, "broken": 0}  # attempts in flight at b at its SIGTERM
    late_b = {"503": 0, "refused": 0, "broken": 0}  # sent to b during its drain
    served_after: dict[str, int] = {}
    for r in results:
        entry = logged.get(r.id)
        if entry is None:
            continue
        tries = attempts(entry)
        retried += len(tries) > 1
        start = entry["t"] - entry["rt"]
        for addr, status, seconds, connected in tries:
            name, end = addresses.get(addr, addr), start + seconds
            failed = status not in ("200", "503")
            if r.phase == "after" and status == "200":
                served_after[name] = served_after.get(name, 0) + 1
            if name == a.name and failed and end >= t_kill - 0.01:
                at_a["cut off" if connected and start < t_kill else "refused"] += 1
            if name == b.name and start < t_term and end >= t_term - 0.01:
                at_b["broken" if failed else status] += 1
            elif name == b.name and t_term <= start <= t_exit:
                key = "503" if status == "503" else ("broken" if connected else "refused")
                if failed or status == "503":
                    late_b[key] += 1
            start = end
    log(
        f"nginx retried {retried} requests on another replica; {a.name} after its SIGKILL: "
        f"{at_a['cut off']} attempts cut off, {at_a['refused']} refused (all retried)"
    )
    log(
        f"{b.name} at its SIGTERM: {facts['in_flight_b']:.0f} requests in flight by its "
        f"metrics, {sum(at_b.values())} attempts by nginx's log: {at_b['200']} answered "
        f"200, {at_b['503']} 503, {at_b['broken']} broken; during its {facts['drain_s']:.1f} s "
        f"drain, attempts refused: {late_b['refused']}, answered 503: {late_b['503']}, broken "
        f"before being read: {late_b['broken']} (retried)"
    )
    log("answered after the faults, by replica:", served_after)
    if hasattr(replicas[0], "memory"):
        log("memory:", ", ".join(f"{r.name} {r.memory()}" for r in replicas))
    else:
        log(
            "memory:",
            ", ".join(
                f"{r.name} RSS {r.rss_mb()[0]:.0f} MB (peak {r.rss_mb()[1]:.0f})" for r in replicas
            ),
        )

    lost_b = at_b["broken"]
    print(
        f"[scale-fault] lost accepted requests: {lost_b}, statuses other than 200/503: "
        f"{totals['other'] + totals['no_retry_after']}, transport errors: {totals['error']}, "
        f"hangs: {totals['hang']}",
        flush=True,
    )
    if totals["error"]:
        failures.append(f"{totals['error']} requests failed in transport (lost)")
    if totals["other"] or totals["no_retry_after"]:
        failures.append(
            f"{totals['other']} statuses other than 200/503, "
            f"{totals['no_retry_after']} 503 without Retry-After"
        )
    if totals["hang"]:
        failures.append(f"{totals['hang']} requests took longer than {DEADLINE_S:.0f} s")
    if totals["bad_count"]:
        failures.append(f"{totals['bad_count']} answers without 1000 strands")
    if lost_b:
        failures.append(f"{lost_b} requests in flight at {b.name} at its SIGTERM were broken")
    if broken_read:
        failures.append(
            f"{len(broken_read)} requests read by nginx were broken before an answer: "
            + ", ".join(r.first_id for r in broken_read[:5])
        )
    if missing:
        failures.append(f"{len(missing)} answered requests are missing from nginx's log")
    for phase in ("before", "during", "after"):
        if not any(r.phase == phase and r.status == 200 for r in results):
            failures.append(f"no request succeeded {phase} the faults")
    if len(served_after) < len(replicas):
        failures.append(f"after the faults only {sorted(served_after)} answered")
    for f in failures:
        log("FAIL:", f)
    if not failures:
        log("OK")
    return 1 if failures else 0


def memory_test(workdir: Path, env: dict[str, str]) -> int:
    """One replica, as the container runs it: RSS idle, after 1K and after 30K strands."""
    png = orientation_png()
    replica = HostReplica("memory", env, workdir)
    replica.start()
    try:
        while not replica.ready():
            if replica.proc.poll() is not None:
                print(replica.log_text())
                return 1
            time.sleep(0.5)
        log(f"ready: RSS {replica.rss_mb()[0]:.0f} MB")
        for strands, clients, count in ((1000, 8, 80), (30000, 4, 12)):
            load = Load(
                f"http://{replica.address}",
                png,
                clients=clients,
                strands=strands,
                max_requests=count,
            )
            lat = []
            with ThreadPoolExecutor(clients) as pool:
                for f in [pool.submit(load.client_loop, k) for k in range(clients)]:
                    f.result()
            lat = [1000 * r.latency for r in load.results if r.status == 200]
            rss, hwm = replica.rss_mb()
            log(
                f"{strands} strands, {clients} clients, {len(lat)} × 200: p50 "
                f"{percentile(lat, 0.5):.0f} ms; RSS {rss:.0f} MB, peak {hwm:.0f} MB"
            )
    finally:
        replica.stop()
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--host", action="store_true", help="replicas and nginx on this host")
    mode.add_argument("--compose", action="store_true", help="the running compose stack")
    mode.add_argument("--memory", action="store_true", help="one replica's memory")
    p.add_argument("--lb-url", default="http://127.0.0.1:8080")
    p.add_argument("--lb-container", default="hairnet_lb_1")
    p.add_argument("--replicas", default="", help="compose: the 3 container names")
    p.add_argument("--clients", type=int, default=8)
    p.add_argument("--before-s", type=float, default=12)
    p.add_argument("--down-s", type=float, default=3, help="one replica serving, seconds")
    p.add_argument("--after-s", type=float, default=12)
    p.add_argument("--max-requests", type=int, default=20_000)
    p.add_argument("--max-seconds", type=float, default=240, help="give up after this")
    args = p.parse_args()

    workdir = Path(tempfile.mkdtemp(prefix="hairnet-scale-"))
    env = {
        "HAIRNET_WARMUP": "true",
        "MALLOC_ARENA_MAX": "2",
        "MALLOC_MMAP_THRESHOLD_": "268435456",
        "MALLOC_TRIM_THRESHOLD_": "1073741824",
    }
    try:
        if args.memory:
            return memory_test(workdir, env)
        if args.compose:
            replicas = [PodmanReplica(n) for n in args.replicas.split(",") if n]

            def access_log() -> str:
                done = subprocess.run(
                    ["podman", "logs", args.lb_container],
                    capture_output=True,
                    text=True,
                    check=False,
                )
                return done.stdout

            return fault_test(replicas, args.lb_url, access_log, args)
        replicas = [HostReplica(f"replica-{k}", env, workdir) for k in range(3)]
        nginx = None
        try:
            for r in replicas:
                r.start()
            port = free_port()
            nginx = host_nginx(workdir, [r.address for r in replicas], port)
            return fault_test(
                replicas,
                f"http://127.0.0.1:{port}",
                lambda: (workdir / "access.log").read_text(errors="replace"),
                args,
            )
        finally:
            if nginx is not None:
                nginx.send_signal(signal.SIGQUIT)
                try:
                    nginx.wait(10)
                except subprocess.TimeoutExpired:
                    nginx.kill()
            for r in replicas:
                r.stop()
    finally:
        if os.environ.get("HAIRNET_SCALE_KEEP"):
            log("kept", workdir)
        else:
            shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
