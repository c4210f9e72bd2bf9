"""physics._cache: cached kernels are deleted when any kernel source changes (numba only watches one file)."""

from tbi_env.physics import _cache


def test_stale_kernel_caches__deleted_when_a_source_changes(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    for m in _cache.KERNEL_MODULES:
        (tmp_path / f"{m}.py").write_text(f"# {m}\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    monkeypatch.setattr(_cache, "_HERE", tmp_path)
    keep = cache / "spectra.f-10.py311.nbi"  # not a kernel module: never touched
    keep.write_text("x")

    def fill():
        names = (
            "batched.lanes_kernel-97.py311.nbi",
            "batched.lanes_kernel-97.py311.1.nbc",
            "linalg.f-3.py311.nbi",
        )
        for name in names:
            (cache / name).write_text("x")

    fill()
    assert _cache.invalidate_stale_kernel_caches()  # no stamp yet: everything cached is suspect
    assert sorted(p.name for p in cache.iterdir()) == ["spectra.f-10.py311.nbi", "tbi_kernels.sha256"]
    fill()
    assert not _cache.invalidate_stale_kernel_caches()  # same sources: the cache stands
    assert (cache / "batched.lanes_kernel-97.py311.1.nbc").exists()
    (tmp_path / "linalg.py").write_text("# changed\n")
    assert _cache.invalidate_stale_kernel_caches()
    assert not list(cache.glob("batched.*")) and not list(cache.glob("linalg.*")) and keep.exists()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    fill()
    assert not _cache.invalidate_stale_kernel_caches()  # another cache location: left to the user
