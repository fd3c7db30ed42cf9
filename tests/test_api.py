"""The public API: every name resolves, every parameter is documented, keywords are checked.

The two checks python-control keeps for its own API (``control/tests/docstrings_test.py``
and ``kwargs_test.py``): each public function's numpydoc ``Parameters`` section names
every parameter of its signature, and an unknown keyword raises ``TypeError`` naming it.
"""

import inspect
import re
import subprocess
import sys

import pytest

import qarm_ctrl as qc


def _public_callables():
    for name in qc.__all__:
        obj = getattr(qc, name)
        if inspect.isfunction(obj):
            yield name, obj
        elif inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, classmethod | staticmethod):
                    member = member.__func__
                if inspect.isfunction(member):
                    yield f"{name}.{attr}", member


CALLABLES = dict(_public_callables())


def _documented(doc: str) -> set[str]:
    """Parameter names listed in a numpydoc Parameters section (``a, b : type`` too)."""
    m = re.search(r"\n\s*Parameters\n\s*-+\n(.*?)(\n\s*\n\s*[A-Z][a-z]+\n\s*-+\n|\Z)", doc,
                  re.S)
    if not m:
        return set()
    names = set()
    for line in m.group(1).splitlines():
        head = re.match(r"^\s{0,8}(\*{0,2}[A-Za-z_][\w, *]*?)\s*(:|$)", line)
        if head and not line.startswith(" " * 9):
            for n in head.group(1).split(","):
                names.add(n.strip().lstrip("*"))
    return names


def test_every_public_name_resolves_and_import_is_lazy():
    for name in qc.__all__:
        assert getattr(qc, name) is not None
    # A fresh interpreter: importing the package loads neither python-control nor numba.
    code = ("import sys, qarm_ctrl; "
            "print(sorted(m for m in ('control', 'numba', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


@pytest.mark.parametrize("name", sorted(CALLABLES))
def test_every_parameter_is_documented(name):
    func = CALLABLES[name]
    params = [p for p in inspect.signature(func).parameters.values()
              if p.name not in ("self", "cls")]
    wanted = {p.name for p in params}
    if not wanted:
        return
    doc = inspect.getdoc(func) or ""
    missing = wanted - _documented("\n" + doc)
    assert not missing, f"{name}: parameters not documented: {sorted(missing)}"


@pytest.mark.parametrize("name", sorted(n for n, f in CALLABLES.items()
                                        if "." not in n or n.split(".")[1] != "from_dict"))
def test_an_unknown_keyword_raises_type_error_naming_it(name):
    func = CALLABLES[name]
    sig = inspect.signature(func)
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        pytest.skip("takes **kwargs: checked by the test below")
    with pytest.raises(TypeError, match="no_such_keyword"):
        func(no_such_keyword=1) if "." not in name or _is_static(name) else \
            func(None, no_such_keyword=1)


def _is_static(name: str) -> bool:
    cls_name, attr = name.split(".")
    return isinstance(vars(getattr(qc, cls_name))[attr], classmethod | staticmethod)


@pytest.mark.parametrize("call", [
    lambda: qc.Design.paper("hover").simulate("torque-step", duration=0.1, no_such_keyword=1),
    lambda: qc.Design.paper("hover").sensitivity("tau_y", no_such_keyword=1),
    lambda: qc.Design.paper("hover").robustness_map(no_such_keyword=1),
    lambda: qc.Design.paper("hover").report(no_such_keyword=1),
])
def test_keyword_passing_methods_reject_unknown_keywords(call):
    with pytest.raises(TypeError, match="no_such_keyword"):
        call()
