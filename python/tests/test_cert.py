"""Keys, certificates and designs: the same files as the CLI, accepted both ways."""

import json
import os
import stat

import pytest

import sei

AT = "2026-12-16T12:00:00Z"


@pytest.fixture()
def keys(tmp_path):
    info = sei.keygen(tmp_path / "keys", "acme")
    return tmp_path / "keys", info


def test_keygen_files(keys):
    d, info = keys
    assert set(info) == {"secret_key", "public_key", "key_id"}
    assert stat.S_IMODE(os.stat(d / "acme.key").st_mode) == 0o600
    # A second keygen may not replace the secret.
    with pytest.raises(sei.OutputError):
        sei.keygen(d, "acme")
    with pytest.raises(sei.UsageError):
        sei.keygen(d, "bad name")


def test_python_certificate_verifies_with_cli(root, cli, keys, tmp_path):
    d, info = keys
    A, B, C, D = sei.ibr_model(root / "specs/ibr/gfm-pogaku.json")
    out = tmp_path / "gfm.cert.json"
    r = sei.certify((A, B, C, D), d / "acme.key", "GFM-390", out, issued_at=AT)
    assert r["gamma"] == "4.42769217"  # gamma_upper (1 + 1e-6), 9 digits rounded up
    assert out.read_text() == r["text"]
    v = cli("gain-cert", "verify", "--cert", out, "--pub", d / "acme.pub", "--json")
    assert v.returncode == 0, v.stderr
    assert json.loads(v.stdout)["gamma"] == "4.42769217"
    # ... and in Python too, with the payload.
    p = sei.verify(out, d / "acme.pub")
    assert p["payload"]["product"] == "GFM-390" and p["key_id"] == info["key_id"]
    assert p["gamma"] == pytest.approx(4.42769217, rel=1e-15)
    # The certificate and its opening may not be replaced, nor the key be an output.
    with pytest.raises(sei.OutputError):
        sei.certify((A, B, C, D), d / "acme.key", "GFM-390", out, issued_at=AT)
    with pytest.raises(sei.OutputError):
        sei.certify((A, B, C, D), d / "acme.key", "x", d / "acme.key", force=True)


def test_cli_certificate_verifies_in_python(root, cli, keys, tmp_path):
    d, _ = keys
    model = tmp_path / "m.model.json"
    assert cli("gain-cert", "model", "--ibr", "specs/ibr/gfm-kiv78.json", "--out", model).returncode == 0
    out = tmp_path / "cli.cert.json"
    r = cli("gain-cert", "certify", "--model", model, "--key", d / "acme.key",
            "--product", "GFM-78", "--out", out)
    assert r.returncode == 0, r.stderr
    p = sei.verify(out, [d / "acme.pub"])
    assert p["payload"]["gamma"] == "2.93101257"
    # The same model certified from Python: the same gamma string.
    again = sei.certify(model, d / "acme.key", "GFM-78", tmp_path / "py.cert.json")
    assert again["gamma"] == p["payload"]["gamma"]


def test_tampered_and_untrusted_are_refused(root, keys, tmp_path):
    d, _ = keys
    out = tmp_path / "c.cert.json"
    sei.certify(sei.ibr_model(root / "specs/ibr/gfm-pogaku.json"), d / "acme.key", "P", out)
    bad = tmp_path / "bad.cert.json"
    bad.write_text(out.read_text().replace("4.42769217", "1.00000000"))
    with pytest.raises(sei.RejectedError, match="altered"):
        sei.verify(bad, d / "acme.pub")
    other = sei.keygen(tmp_path / "other", "mallory")
    with pytest.raises(sei.RejectedError, match="unknown key"):
        sei.verify(out, other["public_key"])
    with pytest.raises(sei.UsageError):
        sei.verify(out, None)


def test_check_and_design_from_gamma():
    c = sei.check(4.4277, 0.00045, 1.67, 0.36)  # the seed's IBR1 SEI
    assert c.feasible and c.sigma == pytest.approx(0.5 * (1 / 1.67 + 0.00045 / 0.36))
    assert not sei.check(4.4277, 0.00045, 1.0, 0.36).feasible
    with pytest.raises(sei.UsageError, match="gamma"):
        sei.check(float("nan"), 0.00045, 1.67, 0.36)
    d = sei.design(4.4277, sigma=0.3)
    assert d.sigma == pytest.approx(0.3, rel=1e-12)
    assert sei.check(d.gamma, d.alpha, d.beta, d.kappa).feasible
    assert d.beta >= (1 + d.margin) * d.kappa * d.gamma * (1 - 1e-12)
    with pytest.raises(sei.UsageError):
        sei.design(4.4277, objective="fastest")
    with pytest.raises(sei.UsageError):
        sei.design(-1.0)


def test_design_from_certificate_equals_cli(root, cli, tmp_path):
    cert = root / "specs/validate/two-ibr/ibr1.cert.json"
    pub = root / "specs/validate/two-ibr/example-manufacturer.pub"
    r = cli("sei-design", "design", "--cert", cert, "--pub", pub, "--sigma", "0.3",
            "--at", AT, "--out", tmp_path / "cli.design.json", "--json")
    assert r.returncode == 0, r.stderr
    ref = json.loads((tmp_path / "cli.design.json").read_text())
    d = sei.design(cert, trusted=pub, sigma=0.3, at=AT)
    assert d.raw == ref
    out = tmp_path / "py.design.json"
    sei.design(cert, trusted=[pub], sigma=0.3, at=AT, out=out)
    assert out.read_text() == (tmp_path / "cli.design.json").read_text()
    with pytest.raises(sei.OutputError):
        sei.design(cert, trusted=[pub], sigma=0.3, at=AT, out=out)


def test_network_index_equals_cli(root, cli):
    net = root / "specs/networks/two-ibr.json"
    r = cli("sei-design", "network", "--network", net, "--json")
    assert r.returncode == 0, r.stderr
    assert sei.network_index(net) == json.loads(r.stdout)
    assert sei.network_index(json.loads(net.read_text())) == json.loads(r.stdout)
    with pytest.raises(sei.InputError, match="network dict"):
        sei.network_index({"nodes": []})
