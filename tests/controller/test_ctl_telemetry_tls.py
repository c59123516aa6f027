"""MQTT over TLS with username/password against a Mosquitto configured to require both.

The test makes a throwaway CA and a server certificate for 127.0.0.1 with the `openssl` CLI,
writes the broker's config, and runs `khepera run --mqtt mqtts://... --mqtt-ca CA`.
"""

from __future__ import annotations

import asyncio
import json
import signal
import ssl
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import aiomqtt
import pytest

from tests.controller.conftest import Broker

pytestmark = pytest.mark.slow
TIMEOUT = 20.0


def openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


def make_certificates(directory: Path) -> tuple[Path, Path, Path]:
    """(ca.crt, server.crt, server.key): a CA, and a server certificate it signed for
    IP 127.0.0.1 (so the client's host name check passes without --mqtt-insecure)."""
    openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj",
            "/CN=khepera test CA", "-keyout", "ca.key", "-out", "ca.crt", cwd=directory)
    openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=127.0.0.1", "-keyout",
            "server.key", "-out", "server.csr", cwd=directory)
    (directory / "san.ext").write_text("subjectAltName = IP:127.0.0.1\n")
    openssl("x509", "-req", "-in", "server.csr", "-CA", "ca.crt", "-CAkey", "ca.key",
            "-CAcreateserial", "-days", "2", "-extfile", "san.ext", "-out", "server.crt",
            cwd=directory)
    return directory / "ca.crt", directory / "server.crt", directory / "server.key"


def tls_client(broker: Broker, ca: Path, username: str | None,
               password: str | None) -> aiomqtt.Client:
    return aiomqtt.Client("127.0.0.1", broker.port, username=username, password=password,
                          tls_params=aiomqtt.TLSParameters(ca_certs=str(ca),
                                                           cert_reqs=ssl.CERT_REQUIRED),
                          timeout=5.0)


async def test_telemetry_over_tls_with_a_password(broker_factory: Callable[..., Broker],
                                                  tmp_path: Path) -> None:
    ca, cert, key = make_certificates(tmp_path)
    passwords = tmp_path / "passwd"
    subprocess.run(["mosquitto_passwd", "-b", "-c", str(passwords), "robot", "s3cret"],
                   check=True, capture_output=True)
    broker = broker_factory(f"cafile {ca}", f"certfile {cert}", f"keyfile {key}",
                            "tls_version tlsv1.2", "allow_anonymous false",
                            f"password_file {passwords}")
    # Refused: a wrong password over TLS, and plain MQTT on the TLS port.
    with pytest.raises(aiomqtt.MqttError):
        async with tls_client(broker, ca, "robot", "wrong") as intruder:
            await intruder.publish("khepera/tls1/cmd", '{"cmd": "stop"}')
    with pytest.raises(aiomqtt.MqttError):
        async with aiomqtt.Client("127.0.0.1", broker.port, username="robot",
                                  password="s3cret", timeout=3.0) as plain:
            await plain.publish("khepera/tls1/cmd", '{"cmd": "stop"}')

    async with tls_client(broker, ca, "robot", "s3cret") as listener:
        await listener.subscribe("khepera/tls1/#", qos=1)
        run = subprocess.Popen(
            [sys.executable, "-m", "controller.cli", "run", "--sim", "default", "--behaviour",
             "braitenberg", "--robot-id", "tls1", "--telemetry-hz", "2",
             "--mqtt", f"mqtts://robot:s3cret@127.0.0.1:{broker.port}", "--mqtt-ca", str(ca),
             "--no-status"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        seen: dict[str, str] = {}
        try:
            async with asyncio.timeout(TIMEOUT):
                async for message in listener.messages:
                    leaf = str(message.topic).rsplit("/", 1)[-1]
                    assert isinstance(message.payload, bytes)
                    seen.setdefault(leaf, message.payload.decode())
                    if {"status", "state", "sensors", "odometry"} <= seen.keys():
                        break
            # A command over TLS reaches the controller and is acknowledged.
            await listener.publish("khepera/tls1/cmd", '{"cmd": "stop"}', qos=1)
            async with asyncio.timeout(TIMEOUT):
                async for message in listener.messages:
                    if str(message.topic).endswith("/ack"):
                        assert isinstance(message.payload, bytes)
                        assert json.loads(message.payload)["cmd"] == "stop"
                        break
        finally:
            run.send_signal(signal.SIGINT)
            try:
                # generous: a loaded 2-core CI machine takes seconds to tear a Python process down
                _, err = await asyncio.to_thread(run.communicate, timeout=30)
            finally:
                if run.poll() is None:  # never leave a controller running after the test
                    run.kill()
                    run.wait()
    assert seen["status"] == "online"
    assert json.loads(seen["state"])["behaviour"] == "braitenberg"
    assert len(json.loads(seen["sensors"])["proximity"]) == 8
    assert run.returncode == 130, err.decode()
    assert "0 commands rejected" in err.decode() and "motors stopped: yes" in err.decode()
