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

`analyse` is what the grader calls. The source is the student's, so the work is bounded:
code over `MAX_CELL_CHARS` per cell or `MAX_CODE_CHARS` in all is refused before it is
parsed, and the parse and the analysis run in a forked child process (`bounded`) limited to
`ANALYSIS_CPU_S` seconds of CPU and `ANALYSIS_MEMORY_MB` more memory, which sends its
answer back as JSON. Before that, one 2 MB cell cost the grader 35 s of CPU and 1.5 GB,
and deep nesting raised RecursionError in the grader and ended the batch; now such a
notebook gets an error and the grader pays a fork (a few milliseconds).
"""

import ast
import functools
import gc
import json
import math
import os
import re
import select
import signal
import sys
import time
import types

MAX_CELL_CHARS = 100_000     # the solutions' largest code cell has under 4,000
MAX_CODE_CHARS = 500_000     # ... and all their code cells together under 6,000
ANALYSIS_CPU_S = 10          # a solution takes about 0.01 s; 500,000 characters about 2 s
ANALYSIS_MEMORY_MB = 1024    # more than the grader's own memory when the child starts
ANALYSIS_WALL_S = 300        # a backstop only: the CPU limit is the budget
MAX_ANSWER_BYTES = 64 * 2**20


class TooComplex(Exception):
    """Source that Python's parser cannot turn into a tree here (nested too deeply)."""


class AnalysisFailed(Exception):
    """The notebook's source could not be analysed within the limits; the message says why."""


# --- the grader's entry point: bounded ---------------------------------------------------------

def analyse(notebook, equivalents):
    """``{"error", "answers", "library", "findings"}`` for a notebook: its written answers,
    `library_use` and `tampering`; `error` is None, or why its source could not be analysed
    (then the rest is empty and the notebook is not run)."""
    cells = [cell.source for cell in notebook.cells if cell.cell_type == "code"]
    empty = {"error": None, "answers": {}, "library": {}, "findings": []}
    too_big = size_error(cells)
    if too_big:
        return dict(empty, error=too_big)
    _prepare(equivalents)
    try:
        answers, library, findings = bounded(_analyse, notebook, cells, equivalents)
    except AnalysisFailed as failure:
        return dict(empty, error=str(failure))
    return {"error": None, "answers": answers, "findings": findings,
            "library": {problem: tuple(found) for problem, found in library.items()}}


def _analyse(notebook, cells, equivalents):
    trees = parse(cells)
    return written_answers(notebook), library_use(trees, equivalents), tampering(trees)


def size_error(cells):
    """Why the code cells are too big to analyse, or None: checked before any parsing."""
    for number, source in enumerate(cells, start=1):
        if len(source) > MAX_CELL_CHARS:
            return (f"code cell {number} is too long: {len(source):,} characters, larger than "
                    f"the {MAX_CELL_CHARS:,} characters per code cell that the grader reads: "
                    "shorten it")
    total = sum(map(len, cells))
    if total > MAX_CODE_CHARS:
        return (f"the notebook's code is too long: {total:,} characters in all, larger than "
                f"the {MAX_CODE_CHARS:,} that the grader reads: shorten its code cells")
    return None


@functools.lru_cache(maxsize=None)
def _prepared(name):
    return _path_objects(name)


def _prepare(equivalents):
    """Import here, once, what every child needs (IPython's cell transformer, the modules of
    the library equivalents), so that no child pays for it again."""
    python_sources([""])
    for names in equivalents.values():
        for name in names:
            _prepared(name)


def bounded(function, *args):
    """``function(*args)`` (a JSON value) computed in a forked child limited to
    `ANALYSIS_CPU_S` of CPU and `ANALYSIS_MEMORY_MB` more memory than this process has;
    raises `AnalysisFailed` saying why when it cannot finish. What the child does to
    itself (deep recursion, a huge allocation, a crash) costs only the child."""
    cpu_s, memory_mb = ANALYSIS_CPU_S, ANALYSIS_MEMORY_MB   # read now: tests change them
    within = (f"the notebook's code could not be analysed within {cpu_s:g} s / "
              f"{memory_mb:g} MB: ")
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        _child(function, args, read_end, write_end, cpu_s, memory_mb)
    os.close(write_end)
    try:
        data, status, late = _collect(pid, read_end)
    finally:
        os.close(read_end)
    if late:
        raise AnalysisFailed(within + f"it was still running after {ANALYSIS_WALL_S:g} s")
    if os.WIFSIGNALED(status):
        number = os.WTERMSIG(status)
        if number in (signal.SIGXCPU, signal.SIGKILL):
            raise AnalysisFailed(within + f"it used more than {cpu_s:g} s of CPU")
        raise AnalysisFailed(within + f"the analysis crashed ({signal.Signals(number).name})")
    try:
        answer = json.loads(data)
    except (ValueError, RecursionError):
        answer = None
    if not isinstance(answer, dict) or not ("result" in answer or "failed" in answer):
        raise AnalysisFailed(within + "the analysis ended without an answer (exit status "
                             f"{os.waitstatus_to_exitcode(status)})")
    if "failed" in answer:
        raise AnalysisFailed(within + str(answer["failed"]))
    return answer["result"]


def _child(function, args, read_end, write_end, cpu_s, memory_mb):
    """Run in the forked child: compute under the limits, write the JSON answer, exit."""
    status = 1
    try:
        gc.disable()  # a collection would touch, and so copy, every page of the grader's heap
        os.close(read_end)
        _limit(cpu_s, memory_mb)
        try:
            answer = {"result": function(*args)}
        except TooComplex as error:
            answer = {"failed": str(error)}
        except RecursionError:
            answer = {"failed": "its code is nested too deeply to analyse (RecursionError)"}
        except MemoryError:
            answer = {"failed": f"it needs more than {memory_mb:g} MB (MemoryError)"}
        except Exception as error:  # noqa: BLE001  (reported as this notebook's error)
            answer = {"failed": f"the analysis failed ({type(error).__name__}: "
                                f"{str(error)[:200]})"}
        view = memoryview(json.dumps(answer).encode())
        while view:
            view = view[os.write(write_end, view):]
        status = 0
    except BaseException:  # noqa: BLE001  (nothing may escape into the grader's code)
        pass
    finally:
        os._exit(status)


def _limit(cpu_s, memory_mb):
    """Set the child's CPU time limit (SIGXCPU, then SIGKILL a second later), its address
    space (what it has now plus `memory_mb`), and no core files."""
    import resource

    def lower(kind, soft, hard):
        _, ceiling = resource.getrlimit(kind)
        if ceiling != resource.RLIM_INFINITY:
            soft, hard = min(soft, ceiling), min(hard, ceiling)
        resource.setrlimit(kind, (soft, hard))

    lower(resource.RLIMIT_CORE, 0, 0)
    seconds = max(1, math.ceil(cpu_s))
    lower(resource.RLIMIT_CPU, seconds, seconds + 1)
    try:
        with open("/proc/self/statm") as file:
            now = int(file.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return
    limit = now + int(memory_mb * 2**20)
    lower(resource.RLIMIT_AS, limit, limit)


def _collect(pid, fd):
    """``(bytes, wait status, late)``: the child's answer, read until it closes the pipe;
    a child still running after `ANALYSIS_WALL_S` (or when this process is interrupted) is
    killed. The child is always reaped."""
    chunks, size, late, deadline = [], 0, False, time.monotonic() + ANALYSIS_WALL_S
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                late = True
                os.kill(pid, signal.SIGKILL)
                break
            chunk = os.read(fd, 1 << 16)
            size += len(chunk)
            if not chunk or size > MAX_ANSWER_BYTES:
                break
            chunks.append(chunk)
    except BaseException:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        raise
    if size > MAX_ANSWER_BYTES:
        os.kill(pid, signal.SIGKILL)
        chunks = []
    _, status = os.waitpid(pid, 0)
    return b"".join(chunks), status, late


# --- parsing -----------------------------------------------------------------------------------

ALLOWED_GRADING_NAMES = {"check", "CheckFailed"}
GRADING = "rlcourse_machinery.grading"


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
    """``[(cell_number, tree or None)]`` for the code cells (None: a syntax error, which
    fails when the cell runs). Raises `TooComplex` for a cell nested too deeply for the
    parser: Python may still compile and run it, so it cannot be passed over unread."""
    trees = []
    for number, source in enumerate(python_sources(cells), start=1):
        try:
            tree = ast.parse(source)
            _inline_literal_code(tree)
        except (SyntaxError, ValueError):
            tree = None
        except (RecursionError, MemoryError) as error:
            raise TooComplex(f"code cell {number} is nested too deeply to analyse "
                             f"({type(error).__name__})") from None
        trees.append((number, tree))
    return trees


LITERAL_CODE = {"exec", "eval", "compile"}
MAX_INLINED = 100


def _inline_literal_code(tree):
    """Graft into `tree` the code that ``exec``, ``eval`` or ``compile`` get as a string
    literal (on a computed string they are tampering), so that the analysis reads it too:
    ``exec("from rlcourse.tabular.episodes import run_episode")`` must not hide the
    library's function. An ``eval`` is replaced by its expression; the statements of the
    others are added to the cell. At most `MAX_INLINED` strings per cell."""
    todo, inlined = [tree], 0
    while todo and inlined < MAX_INLINED:
        for parent in list(ast.walk(todo.pop())):
            for field, value in ast.iter_fields(parent):
                items = value if isinstance(value, list) else [value]
                for position, node in enumerate(items):
                    code = _literal_code(node)
                    if code is None or inlined >= MAX_INLINED:
                        continue
                    inlined += 1
                    inner = _parse_literal(node.func.id, code)
                    if inner is None:
                        continue
                    todo.append(inner)
                    if not isinstance(inner, ast.expr):
                        tree.body.extend(inner.body)
                    elif isinstance(value, list):
                        value[position] = inner
                    else:
                        setattr(parent, field, inner)


def _literal_code(node):
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
            and node.func.id in LITERAL_CODE and node.args:
        return _constant_str(node.args[0])
    return None


def _parse_literal(function, code):
    """The tree of `code` as `function` reads it (an expression for ``eval``), or None."""
    try:
        return ast.parse(code, mode="eval").body if function == "eval" else ast.parse(code)
    except (SyntaxError, ValueError):
        return None


# --- names and what they refer to ------------------------------------------------------------

IMPORT_MODULE = {"importlib.import_module"}
DUNDER_IMPORT = {"__import__", "builtins.__import__", "importlib.__import__"}
MODULE_LOOKUP = {"sys.modules.get", "sys.modules.__getitem__", "sys.modules.setdefault"}


class _Aliases:
    """What the notebook's names stand for: ``np`` -> ``numpy``, from its imports and from
    its simple assignments of such names (``tab = importlib.import_module("x")``)."""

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

    def bind(self, name, value):
        """Record ``name = value`` when `value` names something; True when that is new."""
        qualified = self.qualify(value)
        if qualified is None or self.names.get(name) == qualified:
            return False
        self.names[name] = qualified
        return True

    def qualify(self, node):
        """The dotted name that `node` stands for, or None: through aliases, attributes,
        ``getattr(x, "name")``, ``sys.modules["m"]``, ``vars(m)["name"]``,
        ``m.__dict__["name"]`` and the import functions; a computed attribute name gives
        ``base.*``. Iterative: a dotted name thousands long must not exhaust the stack."""
        steps = []
        while True:
            if isinstance(node, ast.Attribute):
                steps.append(node.attr)
                node = node.value
            elif self._is_call_of(node, "getattr", 2, 3):
                steps.append(_constant_str(node.args[1]) or "*")
                node = node.args[0]
            elif self._is_call_of(node, "vars", 1, 1):
                steps.append("__dict__")
                node = node.args[0]
            elif isinstance(node, ast.Subscript):
                steps.append(("[]", _constant_str(node.slice)))
                node = node.value
            else:
                break
        current = self._root(node)
        for step in reversed(steps):
            if current is None or current.endswith(".*"):
                break
            current = _step(current, step)
        return current

    def _is_call_of(self, node, builtin, least, most):
        return isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
            and node.func.id == builtin and builtin not in self.names \
            and least <= len(node.args) <= most and not node.keywords

    def _root(self, node):
        if isinstance(node, ast.Name):
            return self.names.get(node.id)
        return self.imported(node, top=True)

    def imported(self, node, top=False):
        """The module that a call of an import function with a constant name returns
        (``importlib.import_module("m")``, ``__import__("a.b", fromlist=[...])``,
        ``sys.modules.get("m")``), or None. ``__import__("a.b")`` returns package ``a``:
        with `top`, that is what is given."""
        if not isinstance(node, ast.Call) or not node.args or not _plain(node.func):
            return None
        function = self.qualify(node.func)
        if function is None and isinstance(node.func, ast.Name):
            function = node.func.id
        module = _constant_str(node.args[0])
        if module is None or function not in IMPORT_MODULE | DUNDER_IMPORT | MODULE_LOOKUP:
            return None
        if function in IMPORT_MODULE and module.startswith("."):
            package = _argument(node, 1, "package")
            package = _constant_str(package) if package is not None else None
            if not package:
                return None
            import importlib.util

            try:
                module = importlib.util.resolve_name(module, package)
            except (ImportError, ValueError):
                return None
        if function in DUNDER_IMPORT and top:
            fromlist = _argument(node, 3, "fromlist")
            empty = fromlist is None or isinstance(fromlist, (ast.List, ast.Tuple)) and \
                not fromlist.elts or isinstance(fromlist, ast.Constant) and not fromlist.value
            return module.split(".")[0] if empty else module
        return module


def _step(current, step):
    """`current` followed by one attribute (or ``*``) or one ``[key]``."""
    if not isinstance(step, tuple):
        return f"{current}.{step}"
    key = step[1]
    if current == "sys.modules":
        return key
    if current.endswith(".__dict__"):
        return f"{current[:-len('.__dict__')]}.{key or '*'}"
    return None


def _plain(node):
    """Whether `node` is a name or a dotted name (``a.b.c``), which qualify without calls."""
    while isinstance(node, ast.Attribute):
        node = node.value
    return isinstance(node, ast.Name)


def _argument(call, position, keyword):
    if len(call.args) > position:
        return call.args[position]
    return next((k.value for k in call.keywords if k.arg == keyword), None)


def _constant_str(node):
    """The text of a string literal, of literals joined with ``+``, or of an f-string
    without fields; else None."""
    parts = []
    while isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        right = _literal(node.right)
        if right is None:
            return None
        parts.append(right)
        node = node.left
    first = _literal(node)
    return None if first is None else first + "".join(reversed(parts))


def _literal(node):
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr) and all(
            isinstance(v, ast.Constant) and isinstance(v.value, str) for v in node.values):
        return "".join(v.value for v in node.values)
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
    aliases, defs, bindings = _Aliases(), {}, []
    for _, tree in trees:
        if tree is None:
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                aliases.add_import(node)
            elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.NamedExpr)):
                binding = _simple_binding(node)
                if binding:
                    bindings.append(binding)
        for node in tree.body:
            for name in _defined_names(node):
                defs.setdefault(name, []).append(node)
    for _ in range(3):  # aliases of aliases, in whatever order ast.walk met them
        if not any([aliases.bind(name, value) for name, value in bindings]):
            break
    return aliases, defs


def _simple_binding(node):
    """``(name, value)`` for ``name = value`` (also annotated, or ``:=``), else None."""
    if isinstance(node, ast.Assign) and len(node.targets) == 1:
        target = node.targets[0]
    elif isinstance(node, (ast.AnnAssign, ast.NamedExpr)) and node.value is not None:
        target = node.target
    else:
        return None
    return (target.id, node.value) if isinstance(target, ast.Name) else None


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


OURS = ("rlcourse", "rlcourse_machinery")      # the course's own packages
TRUSTED = (*OURS, "numpy", "scipy", "torch", "gymnasium")


@functools.lru_cache(maxsize=4096)
def _path_objects(qualified):
    """The objects named by `qualified` and its prefixes, from its top package on, as far
    as they exist (``rlcourse.tabular.episodes.run_episode.__wrapped__`` -> the packages,
    the module, the function, what it wraps). Only trusted packages; a module not imported
    yet is imported only for the course's own (nothing else can hold its functions)."""
    import importlib

    parts = qualified.split(".")
    if parts[0] not in TRUSTED:
        return ()
    current = sys.modules.get(parts[0])
    if current is None and parts[0] in OURS:
        current = importlib.import_module(parts[0])
    if current is None:
        return ()
    objects = [current]
    for index in range(1, len(parts)):
        try:
            current = getattr(current, parts[index])
        except Exception:  # noqa: BLE001  (missing, or a property that raises)
            name = ".".join(parts[:index + 1])
            current = sys.modules.get(name)
            if current is None and parts[0] in OURS and hasattr(objects[-1], "__path__"):
                try:
                    current = importlib.import_module(name)
                except Exception:  # noqa: BLE001
                    current = None
            if current is None:
                break
        objects.append(current)
    return tuple(objects)


def _same(obj, target):
    """`obj` is `target`, or one wraps the other (``functools.wraps``: ``__wrapped__``)."""
    def chain(x):
        out = [x]
        for _ in range(10):
            x = getattr(x, "__wrapped__", None) if not isinstance(x, types.ModuleType) else None
            if x is None:
                break
            out.append(x)
        return out

    mine = chain(obj)
    return any(any(a is b for b in mine) for a in chain(target))


def _refers_to(ref, name):
    """Whether `ref` (a dotted name in the source) reaches the library function `name`:
    it is `name` or an attribute of it (``.__wrapped__``), the same object by another path
    (a submodule, a re-export), or a computed attribute (``base.*``) of a module holding it."""
    if ref == name or ref.startswith(name + "."):
        return True
    found = _prepared(name)
    if len(found) != len(name.split(".")):
        return False
    target = found[-1]
    if ref.endswith(".*"):
        base = ref[:-2]
        if name.startswith(base + "."):
            return True
        holders = _path_objects(base)
        holder = holders[-1] if len(holders) == len(base.split(".")) else None
        return isinstance(holder, types.ModuleType) and any(
            _same(value, target) for value in list(vars(holder).values()))
    return any(_same(obj, target) for obj in _path_objects(ref)[1:])


def library_use(trees, equivalents):
    """``{problem: (qualified name, how)}`` for problems whose graded name is, aliases or
    calls one of its declared equivalents, by whatever route the source names it."""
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
                    match = next((n for n in names if ref and _refers_to(ref, n)), None)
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
        if isinstance(sub, (ast.Attribute, ast.Call, ast.Subscript)):
            qualified = aliases.qualify(sub)
            if qualified:
                yield qualified, None
        elif isinstance(sub, ast.Name):
            yield aliases.qualify(sub), sub.id


# --- tampering -------------------------------------------------------------------------------

WATCHED_MODULES = {"numpy", *OURS, "builtins", "math", "random", "gymnasium", "torch",
                   "IPython", "json", "traceback", "socket", "os", "sys", "io", "time"}
GC_SEARCH = {"gc.get_objects", "gc.get_referrers", "gc.get_referents"}
PROCESS_CALLS = {"os.fork", "os.forkpty", "os.kill", "os.killpg", "os.system",
                 "os.execv", "os.execve", "os.execl", "os.execvp", "os.posix_spawn"}
EXIT_CALLS = {"os._exit", "os.abort", "sys.exit"}
DELETE_CALLS = {"os.remove", "os.unlink", "os.rmdir", "shutil.rmtree", "os.removedirs"}
GRADER_FILES = re.compile(r"result\.json|rlcourse(_machinery)?/grading|grading/checks|(^|/)solutions(/|$)"
                          r"|\bsolutions/\w+\.ipynb")
SYS_MODULES_CHANGES = {f"sys.modules.{m}" for m in ("update", "setdefault", "__setitem__",
                                                     "pop", "popitem", "clear", "__delitem__")}
DICT_CHANGES = (".update", ".setdefault", ".__setitem__", ".pop", ".clear", ".__delitem__")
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
        elif base and base.endswith(".__dict__") and base.split(".")[0] in WATCHED_MODULES:
            add(f"replaced {aliases.qualify(target)}: changing the libraries or checks that "
                "grading relies on is not allowed", cell, node)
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
    if name in SYS_MODULES_CHANGES:
        add("replaced a module in sys.modules", cell, node)
    if name and name.rsplit(".", 2)[-2:-1] == ["__dict__"] and name.endswith(DICT_CHANGES) \
            and name.split(".")[0] in WATCHED_MODULES:
        add(f"replaced an attribute of {name.rsplit('.', 2)[0]} (__dict__): changing the "
            "libraries or checks that grading relies on is not allowed", cell, node)
    module = aliases.imported(node)
    if module:
        _import_finding(module, cell, node, add)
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
