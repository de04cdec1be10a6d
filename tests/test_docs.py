"""docs/ covers every registered scheme, flux, limiter, kernel, integrator and case key, its
links resolve, and nothing in it (or in the code) points outside the repository."""
import re

import pytest

from conftest import ROOT
from hybrid import docs

DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md"))


def test_case_key_reference_is_generated_from_the_code():
    """docs/case-keys.md is exactly what ``python -m hybrid.docs`` writes: a key added to a
    parameter list without regenerating it fails here."""
    assert (DOCS / "case-keys.md").read_text(encoding="utf-8") == docs.case_keys_markdown(), \
        "docs/case-keys.md is stale: run python -m hybrid.docs"


def test_every_case_key_has_a_doc_string():
    assert docs.undocumented() == []


def test_every_key_of_every_registry_is_in_the_reference():
    text = (DOCS / "case-keys.md").read_text(encoding="utf-8")
    for title, _, params, skip in docs.registries():
        assert f"## {title}" in text
        for key in params:
            if key not in skip:
                assert f"| `{key}` |" in text, (title, key)


def test_every_accepted_value_of_a_key_is_in_its_row():
    """A key that takes one of a few values (``one_of``) lists them in its row of
    docs/case-keys.md, whether its doc names them or the generator appends them."""
    text = (DOCS / "case-keys.md").read_text(encoding="utf-8")
    sections = dict(block.partition("\n")[::2] for block in text.split("\n## ")[1:])
    checked = 0
    for title, _, params, skip in docs.registries():
        rows = {line.split("|")[1].strip(): line for line in sections[title].splitlines()
                if line.startswith("| `")}
        for key, p in params.items():
            values = docs.choices(p)
            if key in skip or not values:
                continue
            checked += 1
            assert docs._names_all(rows[f"`{key}`"], values), (title, key, values)
    assert checked >= 20  # the physics, mesh, time, scheme and coupling choices


def _registered_names():
    from hybrid.ale import TRANSPORTS
    from hybrid.boundary.spec import NAMED, TABLES
    from hybrid.fluxes.registry import REGISTRY
    from hybrid.fluxes.reconstruction import LIMITERS
    from hybrid.initial import INITIAL_CONDITIONS
    from hybrid.particles.kernels import KERNELS
    from hybrid.schemes import SCHEMES
    from hybrid.schemes.sph_ale import LIMITERS as PAIR_LIMITERS
    from hybrid.time import INTEGRATORS

    return {"schemes.md": list(SCHEMES), "fluxes.md": [*REGISTRY, *LIMITERS, *PAIR_LIMITERS],
            "boundaries.md": [*NAMED, *TABLES],
            "particles.md": list(KERNELS), "time.md": list(INTEGRATORS),
            "ale.md": list(TRANSPORTS), "case-keys.md": list(INITIAL_CONDITIONS)}


@pytest.mark.parametrize("page, names", sorted(_registered_names().items()))
def test_every_registered_name_is_documented(page, names):
    text = (DOCS / page).read_text(encoding="utf-8")
    missing = [n for n in names if f"`{n}`" not in text and f'"{n}"' not in text]
    assert not missing, f"{page} does not describe {missing}"


def test_links_between_pages_resolve():
    link = re.compile(r"\]\(([^)#\s]+)(#[^)\s]*)?\)")
    for page in PAGES:
        for target, _ in link.findall(page.read_text(encoding="utf-8")):
            if target.startswith(("http://", "https://")):
                continue
            assert (page.parent / target).exists(), f"{page.name}: broken link {target}"


def test_nothing_cites_a_file_outside_the_repository():
    """The code, the tests, the README, the docs and the notebooks name no developer file
    that the repository does not ship (the design notes, the shared folder)."""
    files = [p for ext in ("py", "md", "toml", "ipynb") for p in ROOT.rglob(f"*.{ext}")
             if not any(part.startswith(".") or part in ("runs", "build") for part in
                        p.relative_to(ROOT).parts)]
    outside = re.compile("DESIGN" + r"\.md|\.\./shared|STYLE" + r"\.md")
    hits = [f"{p.relative_to(ROOT)}:{n}" for p in files
            for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
            if outside.search(line)]
    assert hits == [], hits
