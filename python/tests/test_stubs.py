"""The type stubs (python/tandem.pyi) and the docstrings match the module."""

import ast
import pathlib

import tandem

STUB = pathlib.Path(__file__).resolve().parents[1] / "tandem.pyi"
# Names the stub defines for annotations only.
STUB_ONLY = {"JointLimits", "RunResult", "_ContractTask"}


def stub_tree():
    return ast.parse(STUB.read_text())


def test_every_public_name_is_in_the_stub_and_exists():
    tree = stub_tree()
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    runtime = {n for n in dir(tandem) if not n.startswith("__") and n != "tandem"}
    declared = (set(classes) | functions) - STUB_ONLY
    assert runtime - declared == set(), "in the module, not in the stub"
    assert declared - runtime == set(), "in the stub, not in the module"
    for name, node in classes.items():
        if name in STUB_ONLY:
            continue
        cls = getattr(tandem, name)
        for item in node.body:
            attr = None
            if isinstance(item, ast.FunctionDef) and not item.name.startswith("__"):
                attr = item.name
            elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                attr = item.target.id
            if attr and attr not in {"field", "path"}:
                assert hasattr(cls, attr), f"{name}.{attr}"


def test_docstrings():
    for name in dir(tandem):
        if name.startswith("_") or name == "tandem":
            continue
        obj = getattr(tandem, name)
        assert obj.__doc__ and len(obj.__doc__) > 20, name
    text = tandem.QpController.__doc__
    for needed in ["certified", "soft_task", "obstacle_dampers", "step(q, target)", "world", "builder"]:
        assert needed in text, needed
    for method in ["step", "control", "commit"]:
        assert getattr(tandem.QpController, method).__doc__
    assert "(n_u,)" in tandem.Command.__doc__
