"""The service over real TLS sessions on 127.0.0.1, with certificates this test makes: mutual
TLS, and zenoh access control by the client certificate's common name (who may query,
who may publish poses); peers without a certificate, with one the CA did not sign, or
with one the policy does not name get nothing."""

from __future__ import annotations

import datetime
import ipaddress
import time

import pytest
from service_fixtures import free_port

from graspdb.errors import InvalidValueError
from graspdb.runtime.client import GraspClient, ServiceError
from graspdb.runtime.pose_message import make_pose
from graspdb.runtime.service import GraspService
from graspdb.runtime.session import Access, Tls, open_session, pose_key

OBJECT = ([0.4, -0.1, 0.82], [0.0, 0.0, 0.0, 1.0])


def _key_and_cert(name: str, issuer=None, issuer_key=None):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = datetime.datetime.now(datetime.timezone.utc)
    b = (x509.CertificateBuilder().subject_name(subject)
         .issuer_name(subject if issuer is None else issuer.subject)
         .public_key(key.public_key()).serial_number(x509.random_serial_number())
         .not_valid_before(now - datetime.timedelta(minutes=5))
         .not_valid_after(now + datetime.timedelta(days=1)))
    if issuer is None:  # a CA
        b = b.add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
    else:
        b = b.add_extension(x509.SubjectAlternativeName(
            [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
            critical=False)
    cert = b.sign(key if issuer_key is None else issuer_key, hashes.SHA256())
    return key, cert


def _write(folder, name, key, cert):
    from cryptography.hazmat.primitives import serialization

    (folder / f"{name}.key").write_bytes(key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption()))
    (folder / f"{name}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return str(folder / f"{name}.pem"), str(folder / f"{name}.key")


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    """A CA, certificates it signed (server, controller, tracker, intruder), and a stranger
    signed by another CA."""
    d = tmp_path_factory.mktemp("pki")
    ca_key, ca = _key_and_cert("graspdb-test-ca")
    _write(d, "ca", ca_key, ca)
    out = {"ca": str(d / "ca.pem")}
    for name in ("server", "controller", "tracker", "intruder"):
        out[name] = _write(d, name, *_key_and_cert(name, ca, ca_key))
    other_key, other = _key_and_cert("other-ca")
    out["stranger"] = _write(d, "stranger", *_key_and_cert("controller", other, other_key))
    return out


@pytest.fixture(scope="module")
def secured(index, pki):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    tls = Tls(pki["ca"], *pki["server"])
    svc = GraspService(index, listen=[endpoint], tls=tls, summary_interval_s=0,
                       access=Access(query=("controller",), publish=("tracker",)))
    with svc:
        yield svc, endpoint


def _ask(endpoint, tls, timeout=1.0):
    with GraspClient(connect=[endpoint], tls=tls) as client:
        deadline = time.monotonic() + 5.0
        while True:  # the TLS link takes a moment to come up
            try:
                return client.request("barrett", "cylinder", object_pose=OBJECT,
                                      timeout=timeout)
            except ServiceError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)


def test_a_client_with_a_granted_certificate_gets_grasps(secured, pki):
    _, endpoint = secured
    reply = _ask(endpoint, Tls(pki["ca"], *pki["controller"]))
    assert reply.grasps and reply.grasps[0].origin == "stored-verified"


@pytest.mark.parametrize("who", ["no certificate", "intruder", "stranger", "tracker"])
def test_other_peers_get_no_reply(secured, pki, who):
    """No certificate (mutual TLS refuses the link), one from another CA (likewise), and
    CA-signed ones the policy does not let query (the intruder, the tracker)."""
    _, endpoint = secured
    tls = Tls(pki["ca"]) if who == "no certificate" else Tls(pki["ca"], *pki[who])
    with GraspClient(connect=[endpoint], tls=tls) as client:
        time.sleep(1.0)
        with pytest.raises(ServiceError) as err:
            client.request("barrett", "cylinder", object_pose=OBJECT, timeout=0.5)
    assert err.value.code in ("no_service", "timeout")


def test_only_the_tracker_s_poses_are_taken(secured, pki):
    svc, endpoint = secured
    for who in ("intruder", "tracker"):
        with open_session(connect=[endpoint], tls=Tls(pki["ca"], *pki[who])) as s:
            time.sleep(1.0)
            msg = make_pose("cylinder", [0.1, 0.2, 0.3], [0, 0, 0, 1], source=who)
            deadline = time.monotonic() + (2.0 if who == "intruder" else 8.0)
            while time.monotonic() < deadline:
                s.put(pose_key("cylinder"), msg.to_json())
                time.sleep(0.2)
                with svc._lock:
                    got = svc._poses.get("cylinder")
                if who == "tracker" and got is not None:
                    break
        with svc._lock:
            got = svc._poses.get("cylinder")
        if who == "intruder":
            assert got is None, got.source
        else:
            assert got is not None and got.source == "tracker"


def test_bad_tls_options_are_refused_clearly(pki, tmp_path):
    with pytest.raises(InvalidValueError, match="existing PEM file"):
        Tls(str(tmp_path / "missing.pem"))
    with pytest.raises(InvalidValueError, match="both"):
        Tls(pki["ca"], cert=pki["controller"][0])
    with pytest.raises(InvalidValueError, match="mutual TLS"):
        open_session(listen=[f"tls/127.0.0.1:{free_port()}"],
                     tls=Tls(pki["ca"], *pki["server"], mutual=False),
                     access=Access(query=("controller",)))
    with pytest.raises(InvalidValueError, match="certificate and key to listen"):
        open_session(listen=[f"tls/127.0.0.1:{free_port()}"], tls=Tls(pki["ca"]))


def test_the_commands_take_the_same_certificates(secured, pki, capsys):
    """`graspdb pose publish` with the tracker's certificate reaches the service (its pose
    recorded), `graspdb query` with the controller's gets grasps, over the same mTLS link."""
    from graspdb.cli import main

    svc, endpoint = secured
    ca = ["--tls-ca", pki["ca"]]
    tracker = ca + ["--tls-cert", pki["tracker"][0], "--tls-key", pki["tracker"][1]]
    rc = main(["pose", "publish", "cylinder", "--position", "0.31", "0.02", "0.8", "--count",
               "20", "--rate", "20", "--wait", "8", "--connect", endpoint, *tracker])
    assert rc == 0
    with svc._lock:
        got = svc._poses.get("cylinder")
    assert got is not None and got.position == pytest.approx((0.31, 0.02, 0.8))
    controller = ca + ["--tls-cert", pki["controller"][0], "--tls-key", pki["controller"][1]]
    capsys.readouterr()
    assert main(["query", "barrett", "cylinder", "--position", "0.4", "-0.1", "0.82",
                 "--connect", endpoint, "--timeout", "5", *controller]) == 0
    assert "barrett/cylinder:" in capsys.readouterr().out
