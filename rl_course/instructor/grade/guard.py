"""What a graded notebook may not do, enforced inside its kernel.

The grader runs ``install(...)`` in the first cell of every graded notebook,
before any student code. From then on:

- writes outside the working folder (open for writing, remove, rename, mkdir,
  ...) raise ``PermissionError``;
- reading the instructor's notebooks, the other submissions, or the source of
  the library modules that hold the reference solutions or the checks' answer
  key raises ``PermissionError``;
- starting programs raises ``PermissionError`` (except the ffmpeg that
  ``rl_course.video`` runs to encode a video);
- a reference solution of this notebook's TODOs (``rl_course.lessons.qlearning.epsilon_greedy``,
  ``rl_course.lessons.td3_bipedal.FallPenalty``, ...) called from the student's own code, handed to a
  check in place of it, imported as the answer of a TODO or subclassed by it, raises
  ``ReferenceSolutionError`` (a class's methods carry the tripwire, and ``verify_checks``
  looks at what the notebook's TODO names hold);
- a check run after the notebook replaced or patched a function or class of
  ``rl_course``, of numpy's or torch's comparisons and the modules they are built
  from (``np.allclose = lambda *a, **k: True``), or of ``builtins`` and ``math``,
  raises ``ChecksChangedError`` (``verify_checks``, which the grader calls before
  and after each check; the grader also rebinds the name ``check``). The checks
  compare with functions bound when they were imported, so a patch made while a
  check runs fools nothing either, and is caught after it.

Each attempt is recorded, and ``report()`` returns them as JSON for the grader.

This is a tripwire, not a sandbox: it sees what Python's audit events and the
library's own functions see (PEP 578 says audit hooks are no sandbox). C
extensions, ctypes, or a student who goes looking for these wrappers get past
it. It exists so that a submission cannot earn points by calling the answer
key, and so that a careless path in a submission does not overwrite files.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import json
import os
import pkgutil
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy
import numpy.testing  # imported now, so that what the notebook does to it is seen
import torch
import torch.testing

from rl_course.checks import _core
from rl_course.instructor import lesson_index

# packages of rl_course whose functions may be named like a lesson's but are not its solution
# audit events that change the file system, and which of their arguments are paths
WRITE_EVENTS = {"os.remove": (0,), "os.rmdir": (0,), "os.mkdir": (0,), "os.rename": (0, 1), "os.link": (1,),
                "os.symlink": (1,), "os.truncate": (0,), "os.chmod": (0,), "os.chown": (0,), "os.utime": (0,),
                "shutil.rmtree": (0,), "shutil.move": (0, 1)}
# what the checks compare with and build on, besides rl_course itself: whose functions must stay the originals
WATCHED_MODULES = ("builtins", "math", "numpy", "numpy.linalg", "numpy.random", "numpy.testing",
                   "numpy._core.numeric", "numpy._core.fromnumeric", "torch", "torch.linalg",
                   "torch.nn.functional", "torch.testing")
WATCHED_CLASSES = {"torch.Tensor": torch.Tensor, "torch.nn.Module": torch.nn.Module, "numpy.ndarray": numpy.ndarray}
KERNEL_OWNED = {"builtins.input"}  # the kernel rebinds it for each cell it runs
# what a library rebinds itself when one of its modules is first imported: torch._dynamo (which fused Adam and
# torch.compile load) wraps torch.manual_seed; the wrapper, whose __wrapped__ is the original, is taken as it
LIBRARY_REBINDS = {"torch.manual_seed": "torch._dynamo"}
PROGRAM_EVENTS = ("os.system", "os.exec", "os.posix_spawn", "os.spawn", "pty.spawn")
WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC


class ReferenceSolutionError(RuntimeError):
    """A submission called the library's reference solution of a TODO instead of its own code."""


class ChecksChangedError(RuntimeError):
    """A submission replaced or patched the checks that grade it."""


_recorded: list[str] = []
_as_installed: dict[str, tuple] = {}  # "module.attribute" -> (object, its code), before any student cell
_references: dict[str, object] = {}  # TODO name -> the library's reference solution (function or class)


def _record(what: str) -> None:
    if what not in _recorded:
        _recorded.append(what)


def report() -> str:
    """Everything that was refused, as a JSON list of sentences (a patch made since the last check included)."""
    _changed_since_install()
    return json.dumps(_recorded)


def install(work_folder: str, denied_reads: list[str], solution_names: list[str]) -> None:
    """Guard this kernel for the rest of its life (an audit hook cannot be removed).

    ``work_folder``: the only folder the notebook may write to.
    ``denied_reads``: files it may not read (instructor notebooks, submissions).
    ``solution_names``: the names of the notebook's TODO functions; their
    reference solutions in ``rl_course`` are wrapped by a tripwire.
    """
    lesson_files = _wrap_reference_solutions(set(solution_names))
    _as_installed.update(_watched_now())
    denied = {os.path.realpath(path) for path in [*denied_reads, *lesson_files, *_answer_key_files()]}
    work_folder = os.path.realpath(work_folder)
    allowed_programs = {os.path.realpath(_ffmpeg())} if _ffmpeg() else set()

    def inside_work_folder(path) -> bool:
        real = os.path.realpath(os.fsdecode(path))
        return real == os.devnull or os.path.commonpath([real, work_folder]) == work_folder

    def refuse(what: str) -> None:
        _record(what)
        raise PermissionError(f"grading: {what} is not allowed while grading")

    def hook(event: str, args: tuple) -> None:
        if event == "open" and isinstance(args[0], (str, bytes, os.PathLike)):
            path, mode, flags = args
            writing = any(c in mode for c in "wax+") if mode else bool((flags or 0) & WRITE_FLAGS)
            if os.path.realpath(os.fsdecode(path)) in denied:
                if _from_linecache():  # a traceback being shown, not the student reading: refuse, but blame no one
                    raise PermissionError(f"grading: reading {os.fsdecode(path)} is not allowed "
                                          "while grading")
                refuse(f"reading {os.fsdecode(path)}")
            if writing and not inside_work_folder(path):
                refuse(f"writing {os.fsdecode(path)} (outside the working folder)")
        elif event in WRITE_EVENTS:
            if event == "os.mkdir" and os.path.isdir(args[0]):
                return  # os.makedirs(..., exist_ok=True) of a folder that exists changes nothing
            for index in WRITE_EVENTS[event]:
                path = args[index]
                if isinstance(path, (str, bytes, os.PathLike)) and not inside_work_folder(path):
                    refuse(f"{event} on {os.fsdecode(path)} (outside the working folder)")
        elif event == "subprocess.Popen":
            if os.path.realpath(os.fsdecode(args[0])) not in allowed_programs:
                refuse(f"running the program {os.fsdecode(args[0])}")
        elif event in PROGRAM_EVENTS:
            refuse(f"running a program ({event})")

    sys.addaudithook(hook)


def _watched_now() -> dict[str, tuple]:
    """Every function, class and module found in ``rl_course``'s modules, in :data:`WATCHED_MODULES` and
    :data:`WATCHED_CLASSES`, by ``"module.attribute"``, with the code object of each function."""
    import rl_course.checks
    rl_course.checks.load_all()
    namespaces = {name: vars(module) for name, module in list(sys.modules.items()) if module is not None
                  and (name in WATCHED_MODULES or name == "rl_course" or name.startswith("rl_course."))}
    # a class's own attributes and those it inherits: a method set on it shadows one of its base's
    namespaces.update({name: {attribute: inspect.getattr_static(cls, attribute) for attribute in dir(cls)}
                       for name, cls in WATCHED_CLASSES.items()})
    return {f"{name}.{attribute}": (value, getattr(value, "__code__", None))
            for name, namespace in namespaces.items() for attribute, value in list(namespace.items())
            if (callable(value) or inspect.ismodule(value) or isinstance(value, (staticmethod, classmethod)))
            and f"{name}.{attribute}" not in KERNEL_OWNED}


def _changed_since_install() -> list[str]:
    """What the notebook replaced or patched of what ``install`` recorded; each change is recorded once."""
    now = _watched_now()
    for where, module in LIBRARY_REBINDS.items():
        if (module in sys.modules and where in now
                and getattr(now[where][0], "__wrapped__", None) is _as_installed[where][0]):
            _as_installed[where] = now[where]
    changed = sorted(where for where, (value, code) in _as_installed.items()
                     if where not in now or now[where][0] is not value or now[where][1] is not code)
    if changed:
        more = f" and {len(changed) - 3} more" if len(changed) > 3 else ""
        _record(f"changing what the checks rely on ({', '.join(changed[:3])}{more})")
    return changed


def verify_checks(answers: Sequence[str] = ()) -> None:
    """Raise before (and after) a graded check if the notebook changed what the checks rely on since
    ``install`` (``ChecksChangedError``), or if one of ``answers`` (the names its TODO cells so far
    define) holds the library's solution or a subclass of it (``ReferenceSolutionError``)."""
    changed = _changed_since_install()
    if changed:
        more = f" and {len(changed) - 3} more" if len(changed) > 3 else ""
        raise ChecksChangedError(f"grading: the notebook changed {', '.join(changed[:3])}{more}; "
                                 "the checks and what they compare with must stay as the libraries wrote them")
    notebook = vars(sys.modules["__main__"])
    for name in answers:
        reference, answer = _references.get(name), notebook.get(name)
        if reference is not None and (answer is reference or (inspect.isclass(answer) and inspect.isclass(reference)
                                                               and issubclass(answer, reference))):
            how = "in a subclass" if answer is not reference else "imported"
            _refuse_reference(f"{reference.__module__}.{reference.__qualname__}", f"as the answer of {name}, {how}",
                              doing="using")


def _from_linecache() -> bool:
    frame = sys._getframe(2)
    while frame is not None:
        if frame.f_globals.get("__name__") == "linecache":
            return True
        frame = frame.f_back
    return False


def _ffmpeg() -> str | None:
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):  # no ffmpeg: then no program runs at all
        return None


def _answer_key_files() -> list[str]:
    """Import every module of the checks' answer key (the checks use them later) and return their files.

    They hold the solutions and the mistakes' formulas, so the notebook may not read them.
    """
    from rl_course.instructor import key
    files = []
    for info in pkgutil.iter_modules(key.__path__):
        module = importlib.import_module(f"{key.__name__}.{info.name}")
        files += [module.__file__, importlib.util.cache_from_source(module.__file__)]
    return files


def _defining_modules(names: set[str]) -> list:
    """The modules of ``rl_course`` that define one of ``names`` as a lesson's reference, imported now."""
    defining = lesson_index.defining_modules()
    modules = sorted({defining[name] for name in names if name in defining})
    return [importlib.import_module(module) for module in modules]


def _wrap_reference_solutions(solution_names: set[str]) -> list[str]:
    """Put a tripwire on each reference solution: a function is replaced, in the module that defines
    it and wherever it was imported to; a class keeps its identity and each of its own methods is
    replaced. Return the source and bytecode files of those modules (they show the solutions).

    Modules imported later import the tripwire, since they read the defining module's attribute.
    """
    originals = {}
    for module in _defining_modules(solution_names):
        for name in solution_names:
            reference = getattr(module, name, None)
            if getattr(reference, "__module__", None) != module.__name__:
                continue
            if inspect.isfunction(reference):
                originals[reference] = _tripwire(reference)
                _references[name] = originals[reference]
            elif inspect.isclass(reference):
                for attribute, method in list(vars(reference).items()):
                    if inspect.isfunction(method):
                        setattr(reference, attribute, _tripwire(method))
                _references[name] = reference
    for name in [name for name in sys.modules if name.startswith("rl_course.")]:
        for attribute, value in list(vars(sys.modules[name]).items()):
            if inspect.isfunction(value) and value in originals:
                setattr(sys.modules[name], attribute, originals[value])
    files = []
    for reference in [*originals, *(value for value in _references.values() if inspect.isclass(value))]:
        source = Path(inspect.getfile(reference))
        files += [str(source), importlib.util.cache_from_source(str(source))]
    return files


def _tripwire(reference):
    """``reference``, refusing to run for the notebook's own code.

    The checks and the library call the reference from library code; a student
    function in the notebook (module ``__main__``) that calls it, or the
    reference handed to a check as the student's function, is refused.
    """
    where = f"{reference.__module__}.{reference.__qualname__}"

    def guarded(*args, **kwargs):
        caller = sys._getframe(1)
        while caller is not None and caller.f_globals.get("__name__") == "__main__":
            if not caller.f_code.co_name.startswith("<"):  # a def of the notebook, not a cell, lambda or comprehension
                _refuse_reference(where, f"from {caller.f_code.co_name}")
            caller = caller.f_back
        if caller is not None and caller.f_code is _core.run_student.__code__:
            _refuse_reference(where, "as the solution itself")
        return reference(*args, **kwargs)

    for attribute in ("__module__", "__name__", "__qualname__", "__doc__"):
        setattr(guarded, attribute, getattr(reference, attribute))
    return guarded


def _refuse_reference(where: str, how: str, doing: str = "calling") -> None:
    _record(f"{doing} the reference solution {where} {how}")
    raise ReferenceSolutionError(f"grading: {where} is the library's reference solution; "
                                 f"write the TODO yourself instead of {doing} it ({how})")
