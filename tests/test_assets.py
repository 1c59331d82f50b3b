"""Asset locator: the environment variable, the default ../shared/assets, and missing assets."""

from __future__ import annotations

from pathlib import Path

import pytest

from contacthandover import assets
from contacthandover.errors import AssetError, UnknownObjectError


def _fake_root(tmp_path: Path) -> Path:
    root = tmp_path / "assets"
    for rel in assets.REQUIRED_FILES:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("x\n")
    return root


def test_env_var_takes_precedence(tmp_path, monkeypatch):
    root = _fake_root(tmp_path)
    monkeypatch.setenv(assets.ENV_VAR, str(root))
    assert assets.assets_root() == root
    assert assets.asset_path("human/human.urdf") == root / "human/human.urdf"


def test_env_var_not_an_assets_folder_is_an_error(tmp_path, monkeypatch):
    monkeypatch.setenv(assets.ENV_VAR, str(tmp_path / "nothing-here"))
    with pytest.raises(AssetError, match=assets.ENV_VAR):
        assets.assets_root()


def test_default_is_shared_assets_next_to_the_repo(monkeypatch, tmp_path):
    monkeypatch.delenv(assets.ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    default = assets.REPO_ROOT.parent / "shared" / "assets"
    if not (default / assets.REQUIRED_FILES[0]).is_file():
        pytest.skip("no ../shared/assets next to this checkout")
    assert assets.assets_root() == default


def test_user_cache_is_the_last_resort(monkeypatch, tmp_path):
    monkeypatch.delenv(assets.ENV_VAR, raising=False)
    monkeypatch.setattr(assets, "REPO_ROOT", tmp_path / "repo")  # no ../shared/assets there
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    cached = _fake_root(tmp_path / "cache" / "contacthandover")
    assert assets.assets_root() == cached


def test_missing_everywhere_names_the_fix(monkeypatch, tmp_path):
    monkeypatch.delenv(assets.ENV_VAR, raising=False)
    monkeypatch.setattr(assets, "REPO_ROOT", tmp_path / "repo")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    with pytest.raises(AssetError) as info:
        assets.assets_root()
    message = str(info.value)
    assert "\n" not in message and "--download" in message and assets.ENV_VAR in message


def test_missing_file_inside_root(tmp_path, monkeypatch):
    monkeypatch.setenv(assets.ENV_VAR, str(_fake_root(tmp_path)))
    with pytest.raises(AssetError, match="ycb/nothing.urdf"):
        assets.asset_path("ycb/nothing.urdf")


def test_unknown_and_unavailable_objects():
    try:
        assets.assets_root()
    except AssetError:
        pytest.skip("assets not installed")
    with pytest.raises(UnknownObjectError, match="unavailable"):
        assets.resolve_object("hand")
    with pytest.raises(UnknownObjectError, match="unknown object"):
        assets.resolve_object("no_such_thing")
    with pytest.raises(UnknownObjectError, match="YCB"):
        assets.resolve_object("ycb:no_such_thing")
    assert assets.resolve_object("banana").source == "ycb"
    assert assets.resolve_object("Wine Glass").name == "wine_glass"
