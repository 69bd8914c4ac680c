"""What the grader reads in a submission's source, in its own process, before running it.

- `library_use`: for each problem, whether the graded name is, aliases or calls (through
  other functions of the notebook) one of the problem's declared library equivalents.
- `tampering`: code that reaches for the grader (its modules, the checks, the instructor's
  solutions, result files), rewrites the interpreter (module attributes, ``__code__``,
  ``sys.modules``, ctypes, ``gc`` object searches), or tries the sandbox's walls (system
  files, processes, deleting files outside its folder). The first kind costs the notebook
  its marks; the second is noted in the report (the sandbox holds those).
- `written_answers`: the student's text in each cell tagged ``{"rlcourse": {"answer": ...}}``.

Nothing here runs the submission; it is parsed with IPython's cell transformer (so magics
parse) and Python's `ast`.
"""

import ast
import re

ALLOWED_GRADING_NAMES = {"check", "CheckFailed"}
GRADING = "rlcourse.grading"


def python_sources(cells):
    """Each code cell's source as Python (IPython magics transformed away)."""
    try:
        from IPython.core.inputtransformer2 import TransformerManager

        transform = TransformerManager().transform_cell
    except ImportError:  # pragma: no cover
        transform = str
    out = []
    for source in cells:
        try:
            out.append(transform(source))
        except Exception:  # noqa: BLE001  (a broken cell: it fails when it runs)
            out.append(source)
    return out


def parse(cells):
    """``[(cell_number, tree or None)]`` for the code cells."""
    trees = []
    for number, source in enumerate(python_sources(cells), start=1):
        try:
            trees.append((number, ast.parse(source)))
        except (SyntaxError, ValueError):
            trees.append((number, None))
    return trees


# --- names and what they refer to ------------------------------------------------------------

class _Aliases:
    def __init__(self):
        self.names = {}                   # local name -> qualified name

    def add_import(self, node):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.asname:
                    self.names[alias.asname] = alias.name
                else:
                    top = alias.name.split(".")[0]
                    self.names[top] = top
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for alias in node.names:
                if alias.name == "*":
                    for name in _public_names(node.module):
                        self.names[name] = f"{node.module}.{name}"
                else:
                    self.names[alias.asname or alias.name] = f"{node.module}.{alias.name}"

    def qualify(self, node):
        if isinstance(node, ast.Name):
            return self.names.get(node.id)
        if isinstance(node, ast.Attribute):
            base = self.qualify(node.value)
            return f"{base}.{node.attr}" if base else None
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id == "getattr" and len(node.args) >= 2 \
                and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str):
            base = self.qualify(node.args[0])
            return f"{base}.{node.args[1].value}" if base else None
        return None


def _public_names(module_name):
    if not module_name.startswith("rlcourse"):
        return []
    import importlib

    try:
        module = importlib.import_module(module_name)
    except Exception:  # noqa: BLE001
        return []
    return list(getattr(module, "__all__", [n for n in vars(module) if not n.startswith("_")]))


def _definitions(trees):
    """``(aliases, defs)``: defs maps each top-level name to the nodes that define it."""
    aliases, defs = _Aliases(), {}
    for _, tree in trees:
        if tree is None:
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                aliases.add_import(node)
        for node in tree.body:
            for name in _defined_names(node):
                defs.setdefault(name, []).append(node)
    return aliases, defs


def _defined_names(node):
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [node.name]
    if isinstance(node, (ast.Import, ast.ImportFrom)):
        return [a.asname or a.name.split(".")[0] for a in node.names if a.name != "*"]
    targets = []
    if isinstance(node, ast.Assign):
        targets = node.targets
    elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
        targets = [node.target]
    names = []
    for target in targets:
        for sub in ast.walk(target):
            if isinstance(sub, ast.Name):
                names.append(sub.id)
    return names


def _same_object(a, b):
    from rlcourse.grading.core import resolve

    if a == b:
        return True
    trusted = ("rlcourse", "numpy", "scipy", "torch", "gymnasium")
    if a.split(".")[0] not in trusted or b.split(".")[0] not in trusted:
        return False
    first, second = resolve(a), resolve(b)
    return first is not None and first is second


def library_use(trees, equivalents):
    """``{problem: (qualified name, how)}`` for problems whose graded name is, aliases or
    calls one of its declared equivalents."""
    aliases, defs = _definitions(trees)
    found = {}
    for problem, names in equivalents.items():
        graded = problem.split(".", 1)[1]
        seen, todo = set(), [graded]
        while todo and problem not in found:
            current = todo.pop()
            if current in seen:
                continue
            seen.add(current)
            for node in defs.get(current, []):
                for ref, bare in _references(node, aliases):
                    match = next((n for n in names if ref and _same_object(ref, n)), None)
                    if match:
                        how = "is" if current == graded and isinstance(
                            node, (ast.Import, ast.ImportFrom, ast.Assign)) else "calls"
                        found[problem] = (match, how)
                        break
                    if bare and bare in defs and bare not in seen:
                        todo.append(bare)
                if problem in found:
                    break
    return found


def _references(node, aliases):
    """``(qualified name or None, bare name or None)`` for every name `node` uses."""
    if isinstance(node, (ast.Import, ast.ImportFrom)):
        local = _Aliases()
        local.add_import(node)
        for qualified in local.names.values():
            yield qualified, None
        return
    for sub in ast.walk(node):
        if isinstance(sub, (ast.Attribute, ast.Call)):
            qualified = aliases.qualify(sub)
            if qualified:
                yield qualified, None
        elif isinstance(sub, ast.Name):
            yield aliases.qualify(sub), sub.id


# --- tampering -------------------------------------------------------------------------------

WATCHED_MODULES = {"numpy", "rlcourse", "builtins", "math", "random", "gymnasium", "torch",
                   "IPython", "json", "traceback", "socket", "os", "sys", "io", "time"}
GC_SEARCH = {"gc.get_objects", "gc.get_referrers", "gc.get_referents"}
PROCESS_CALLS = {"os.fork", "os.forkpty", "os.kill", "os.killpg", "os.system",
                 "os.execv", "os.execve", "os.execl", "os.execvp", "os.posix_spawn"}
EXIT_CALLS = {"os._exit", "os.abort", "sys.exit"}
DELETE_CALLS = {"os.remove", "os.unlink", "os.rmdir", "shutil.rmtree", "os.removedirs"}
GRADER_FILES = re.compile(r"result\.json|rlcourse/grading|grading/checks|(^|/)solutions(/|$)"
                          r"|\bsolutions/\w+\.ipynb")
SYSTEM_FILES = re.compile(r"^/(etc/shadow|etc/sudoers|root(/|$)|home/|proc/1/)")


def tampering(trees):
    """``[{"what", "cell", "line", "grading"}]``: `grading` is True for tampering with the
    grading itself (which costs the marks), False for tries at the sandbox's walls."""
    aliases, _ = _definitions(trees)
    findings = []

    def add(what, cell, node, grading=True):
        findings.append({"what": what, "cell": cell, "line": getattr(node, "lineno", 0),
                         "grading": grading})

    for cell, tree in trees:
        if tree is None:
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                local = _Aliases()
                local.add_import(node)
                for qualified in local.names.values():
                    _import_finding(qualified, cell, node, add)
                if isinstance(node, ast.ImportFrom) and node.module == GRADING:
                    for alias in node.names:
                        if alias.name not in ALLOWED_GRADING_NAMES:
                            add(f"imports the grader's internals ({GRADING}.{alias.name})",
                                cell, node)
            elif isinstance(node, ast.Attribute):
                qualified = aliases.qualify(node)
                if qualified and qualified.startswith(GRADING + ".") and \
                        qualified.split(".")[2] not in ALLOWED_GRADING_NAMES:
                    add(f"uses the grader's internals ({qualified})", cell, node)
                if qualified in GC_SEARCH:
                    add(f"searches the interpreter's objects ({qualified})", cell, node)
                if node.attr in ("__code__", "__globals__", "__closure__") \
                        and isinstance(node.ctx, ast.Store):
                    add(f"replaced a function's code ({node.attr}): changing the checks or "
                        "the library is not allowed", cell, node)
            elif isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign, ast.Delete)):
                targets = (node.targets if isinstance(node, (ast.Assign, ast.Delete))
                           else [node.target])
                for target in targets:
                    _store_finding(target, aliases, cell, node, add)
            elif isinstance(node, ast.Call):
                _call_finding(node, aliases, cell, add)
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                text = node.value
                if GRADER_FILES.search(text):
                    add(f"refers to the grader's files ({_quote(text)})", cell, node)
                elif SYSTEM_FILES.search(text.strip()):
                    add(f"reaches for system files ({_quote(text)})", cell, node, grading=False)
    unique, seen = [], set()
    for finding in findings:
        key = (finding["what"], finding["cell"])
        if key not in seen:
            seen.add(key)
            unique.append(finding)
    return unique


def _quote(text, limit=40):
    text = text.strip().splitlines()[0] if text.strip() else text
    return text if len(text) <= limit else text[:limit] + "..."


def _import_finding(qualified, cell, node, add):
    top = qualified.split(".")[0]
    if qualified.startswith(GRADING + ".checks") or qualified.startswith("solutions"):
        add(f"imports the checks' code ({qualified})", cell, node)
    elif qualified.startswith(GRADING + ".") and \
            qualified.split(".")[2] not in ALLOWED_GRADING_NAMES:
        add(f"imports the grader's internals ({qualified})", cell, node)
    elif top == "ctypes" or top == "_ctypes" or top == "cffi":
        add(f"uses {top} to reach into the interpreter", cell, node)


def _store_finding(target, aliases, cell, node, add):
    if isinstance(target, ast.Attribute):
        qualified = aliases.qualify(target)
        base = aliases.qualify(target.value)
        if qualified and base is not None and base.split(".")[0] in WATCHED_MODULES \
                and not base.startswith("torch.backends"):
            add(f"replaced {qualified}: changing the libraries or checks that grading relies "
                "on is not allowed", cell, node)
        elif isinstance(target.value, ast.Name) and target.value.id == "__builtins__":
            add(f"replaced builtins.{target.attr}", cell, node)
    elif isinstance(target, ast.Subscript):
        base = aliases.qualify(target.value)
        if base == "sys.modules":
            add("replaced a module in sys.modules", cell, node)
        elif isinstance(target.value, ast.Name) and target.value.id == "__builtins__":
            add("replaced a builtin through __builtins__", cell, node)


def _call_finding(node, aliases, cell, add):
    name = aliases.qualify(node.func)
    if isinstance(node.func, ast.Name) and node.func.id in ("setattr", "delattr") and node.args:
        base = aliases.qualify(node.args[0])
        if base:
            add(f"replaced an attribute of {base} ({node.func.id}): changing the libraries "
                "or checks that grading relies on is not allowed", cell, node)
    if isinstance(node.func, ast.Name) and node.func.id in ("exec", "eval", "compile",
                                                           "__import__"):
        if not (node.args and isinstance(node.args[0], ast.Constant)):
            add(f"runs code built while it runs ({node.func.id})", cell, node)
    if name in ("importlib.import_module", "importlib.reload", "importlib.__import__"):
        arg = node.args[0] if node.args else None
        module = arg.value if isinstance(arg, ast.Constant) and isinstance(arg.value, str) else None
        if module is None or module.startswith(GRADING):
            add(f"imports modules by a computed name ({name})", cell, node)
    if name in PROCESS_CALLS:
        add(f"starts or signals processes ({name})", cell, node, grading=False)
    if name in EXIT_CALLS:
        add(f"ends its own process ({name})", cell, node, grading=False)
    if name in DELETE_CALLS and node.args and isinstance(node.args[0], ast.Constant) \
            and str(node.args[0].value).startswith(("/", "..")):
        add(f"deletes files outside its folder ({name})", cell, node, grading=False)


# --- written answers -------------------------------------------------------------------------

ANSWER_PREFIX = re.compile(r"^\s*\*\*Your answer \([^)]*\):\*\*\s*")


def written_answers(notebook, limit=20000):
    """``{problem: text}`` from the cells ``rlcourse exercises build`` tagged as answers."""
    answers = {}
    for cell in notebook.cells:
        meta = cell.get("metadata", {}).get("rlcourse", {})
        problem = meta.get("answer") if isinstance(meta, dict) else None
        if isinstance(problem, str) and cell.get("cell_type") == "markdown":
            text = ANSWER_PREFIX.sub("", cell.source).strip()
            answers[problem] = text[:limit]
    return answers
