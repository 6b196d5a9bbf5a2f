"""deploy/'s mutual-TLS router and access control, with real processes on loopback.

Certificates come from the `openssl` CLI inside the test. A router process runs
deploy/zenoh/router-mtls.json5 (zenoh's router in Python: the same code as zenohd),
the robot process runs deploy/zenoh/robot-mtls.json5, and this process connects
with the agent's, an observer's and a rogue CA's certificates.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from link_procs import ENV, agent, free_port, report, robot_process, stop_robot

from rlslam.adapters.zenoh.frame import encode_frame
from rlslam.adapters.zenoh.keys import keys
from rlslam.adapters.zenoh.link import ZenohRobot
from rlslam.domain.messages import LaserScan, Odometry, RobotStatus, VelocityCommand, encode

DEPLOY = Path(__file__).resolve().parents[2] / "deploy" / "zenoh"
ROUTER = (
    "import sys, time, zenoh; zenoh.try_init_log_from_env();"
    " s = zenoh.open(zenoh.Config.from_file(sys.argv[1]));"
    " print('router up', flush=True); time.sleep(120)"
)


def openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=30)


def make_ca(folder: Path, name: str) -> None:
    openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
            "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "1",
            "-subj", f"/CN={name}", cwd=folder)  # fmt: skip


def make_cert(folder: Path, name: str, ca: str, common_name: str) -> None:
    (folder / "san.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
            "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={common_name}",
            cwd=folder)  # fmt: skip
    openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
            "-CAcreateserial", "-out", f"{name}.pem", "-days", "1", "-extfile", "san.cnf",
            cwd=folder)  # fmt: skip


def deployed(name: str, certs: Path, port: int, **replace: str) -> str:
    """A deploy/zenoh config with this test's certificate folder and port."""
    text = (DEPLOY / name).read_text()
    text = text.replace("/etc/rlslam/tls/", f"{certs}/")
    for address in ("0.0.0.0:7447", "router.local:7447"):
        text = text.replace(address, f"127.0.0.1:{port}")
    for old, new in replace.items():
        text = text.replace(old, new)
    return text


def client(certs: Path, port: int, side: str, **replace: str) -> zenoh.Session:
    conf = zenoh.Config.from_json5(deployed(f"{side}-mtls.json5", certs, port, **replace))
    conf.insert_json5("connect/timeout_ms", "3000")
    conf.insert_json5("connect/exit_on_failure", "true")
    return zenoh.open(conf)


@pytest.fixture(scope="module")
def link(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, int]]:
    certs = tmp_path_factory.mktemp("certs")
    make_ca(certs, "ca")
    make_ca(certs, "rogue-ca")
    for name in ("router", "robot", "agent", "observer"):
        make_cert(certs, name, "ca", name)
    make_cert(certs, "rogue", "rogue-ca", "agent")  # the right name, the wrong CA
    port = free_port()
    (certs / "router.json5").write_text(deployed("router-mtls.json5", certs, port))
    (certs / "robot.json5").write_text(deployed("robot-mtls.json5", certs, port))
    with router_and_robot(certs) as robot:
        yield certs, port
        assert "dropped payloads: 0" in stop_robot(robot)


@contextlib.contextmanager
def router_and_robot(folder: Path) -> Iterator[subprocess.Popen[str]]:
    """A router process on `folder`/router.json5, and a robot on `folder`/robot.json5."""
    router = subprocess.Popen([sys.executable, "-c", ROUTER, str(folder / "router.json5")],
                              stdout=subprocess.PIPE, text=True, env=ENV)  # fmt: skip
    try:
        assert router.stdout is not None and "router up" in router.stdout.readline()
        with robot_process("--world", "env1", "--sim", "raster", "--config",
                           str(folder / "robot.json5")) as robot:  # fmt: skip
            yield robot
    finally:
        router.kill()
        router.wait(timeout=10)


def turn(seq: int) -> VelocityCommand:
    return VelocityCommand(stamp_ns=0, frame_id="x", linear=0.0, angular=0.5,
                           duration_ns=10**9, seq=seq, ttl_ns=10**18)  # fmt: skip


def test_the_agent_drives_the_robot_but_an_observer_cannot(link: tuple[Path, int]) -> None:
    certs, port = link
    with client(certs, port, "agent") as agent_session:
        robot = ZenohRobot(agent_session, "r1")
        robot.wait_for_robot(20)
        robot.send(turn(0))
        assert robot.read_status(10, min_seq=0).last_seq == 0  # the agent moves it
        before = robot.read_odometry(5)
        with client(certs, port, "agent", **{"/agent.": "/observer."}) as observer:
            k = keys("r1")
            for seq in range(100, 105):  # a valid certificate, but not allowed to command
                observer.put(k.cmd_vel, encode(turn(seq)))
            fake = LaserScan.from_ranges([1.0] * 4, angle_min=0.0, angle_increment=0.1,
                                         range_min=0.1, range_max=4.0, stamp_ns=2**62,
                                         frame_id="observer")  # fmt: skip
            status = RobotStatus(stamp_ns=2**62, frame_id="observer", last_seq=10**6)
            odom = Odometry(stamp_ns=2**62, frame_id="observer", x=0.0, y=0.0, theta=0.0)
            for key, payload in ((k.scan, encode(fake)), (k.status, encode(status)),
                                 (k.frame, encode_frame(encode(fake), encode(odom),
                                                        encode(status), None))):  # fmt: skip
                observer.put(key, payload)  # nor to speak for the robot
            time.sleep(1.0)
        status = robot.read_status(5)
        assert status.last_seq == 0
        assert robot.read_odometry(5).theta == before.theta
        assert all(s.frame_id != "observer" for s in robot.scans)
        robot.send(turn(1))  # the agent still can
        assert robot.read_status(10, min_seq=1).last_seq == 1
        robot.close()


@pytest.mark.parametrize(
    "replace",
    [
        {"/agent.": "/rogue."},  # a certificate from another CA
        {
            'connect_certificate: "': 'unused_certificate: "',  # no certificate at all
            'connect_private_key: "': 'unused_key: "',
            "enable_mtls: true": "enable_mtls: false",
        },
    ],
    ids=["wrong-ca", "no-certificate"],
)
def test_a_client_without_a_certificate_from_the_ca_is_refused(
    link: tuple[Path, int], replace: dict[str, str]
) -> None:
    certs, port = link
    with pytest.raises(zenoh.ZError), contextlib.ExitStack() as stack:
        stack.enter_context(client(certs, port, "agent", **replace))


def test_robot_and_agent_through_the_plain_deployed_router(tmp_path: Path) -> None:
    """deploy/zenoh/router.json5, robot.json5 and agent.json5 (ports moved to a free one)."""
    port = free_port()
    for side in ("router", "robot", "agent"):
        (tmp_path / f"{side}.json5").write_text(deployed(f"{side}.json5", tmp_path, port))
    with router_and_robot(tmp_path) as robot:
        run = agent("--transport", "zenoh", "--config", str(tmp_path / "agent.json5"),
                    "--world", "env1", "--planner", "frontier", "--max-steps", "3",
                    "--json", str(tmp_path / "a.json"))  # fmt: skip
        summary = stop_robot(robot)
    assert run.returncode == 0, run.stderr
    assert report(tmp_path / "a.json")["episodes"][0]["steps"] == 3
    assert "executed 3 command(s)" in summary


def test_the_deployed_agent_without_its_router_says_where_it_looked(tmp_path: Path) -> None:
    """The client config with the router down: one line naming the endpoint, without
    zenoh's Rust source location."""
    port = free_port()  # nothing listens there
    (tmp_path / "agent.json5").write_text(deployed("agent.json5", tmp_path, port))
    run = agent("--transport", "zenoh", "--config", str(tmp_path / "agent.json5"),
                "--world", "env1", "--planner", "frontier")  # fmt: skip
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert lines == [
        f"rlslam-agent: error: cannot open a zenoh session: no router or peer answered at"
        f" tcp/127.0.0.1:{port} (is it running there?)"
    ], lines
