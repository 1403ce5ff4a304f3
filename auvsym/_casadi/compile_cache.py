"""Generate -> build -> load: CasADi Functions as compiled C for Python-side use.

Three stages, each callable alone (docs/architecture.md, after acados):

1. :func:`generate` writes the C source of one or more ``casadi.Function`` objects with
   ``casadi.CodeGenerator`` and returns it with its content key.
2. :func:`build` compiles the source with the system C compiler into a shared library inside the
   cache directory. The library lives in a folder named by a SHA-256 of the generated source, the
   CasADi version, the compiler and the flags, next to a ``manifest.json``; a folder whose
   manifest matches is reused without compiling. Every file is written to a temporary name in
   the same folder and moved into place with :func:`os.replace`, so two processes building the
   same key at once each produce a complete library and neither sees a half-written one.
3. :func:`load` opens the library with ``casadi.external``.

:func:`compile_functions` runs the three stages and, when no C compiler is available, falls back
to CasADi's virtual machine (the original Functions) with one :class:`CompilerWarning` per
process.

Environment: ``AUVSYM_CACHE`` (cache directory, default ``~/.cache/auvsym``), ``AUVSYM_CC``
(compiler; default ``$CC``, else ``cc``, ``gcc`` or ``clang`` on ``PATH``; a value that is not
an executable means "no compiler"), ``AUVSYM_CFLAGS`` (default: :func:`flags_for` the source,
``-O2``, or ``-O0`` for a source of :data:`LARGE_SOURCE` characters or more).

:func:`compile_many` builds several libraries at once (one compiler process per core), for a
caller that knows its Functions in advance.

The embedded C export (``auvsym codegen``) uses only :func:`find_compiler` from this module:
it generates a self-contained controller with ``casadi_int = int``, which ``casadi.external``
cannot load back (docs/casadi-notes.md).
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import casadi as ca

from auvsym.errors import CodegenError

__all__ = [
    "CompilerWarning",
    "GeneratedSource",
    "BuiltLibrary",
    "CompiledFunctions",
    "cache_dir",
    "find_compiler",
    "default_flags",
    "flags_for",
    "LARGE_SOURCE",
    "generate",
    "build",
    "load",
    "compile_functions",
    "compile_many",
]

#: Bumped when the layout of the cache or the build command changes.
CACHE_FORMAT = 2
#: Characters of generated C from which the default optimisation is ``-O0``: gcc's time on
#: CasADi's straight-line code grows faster than its size at -O1 and -O2 (a 460 KB objective
#: of check-gains: 1.4 s at -O0, 7.4 s at -O1, 9.3 s at -O2 on this machine), while such a
#: function runs about as fast at -O0 (measured 38 us against 72 us per call: it is bound by
#: loads and stores of its intermediates either way). Below it, ``-O2``.
LARGE_SOURCE = 256_000

_LIB_SUFFIX = ".dylib" if sys.platform == "darwin" else ".so"


class CompilerWarning(UserWarning):
    """No C compiler: auvsym runs the CasADi virtual machine instead (slower, same results)."""


_warned_no_compiler = False


def cache_dir() -> Path:
    """The cache directory: ``$AUVSYM_CACHE`` or ``~/.cache/auvsym``."""
    env = os.environ.get("AUVSYM_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "auvsym"


def find_compiler(cc: str | None = None) -> str | None:
    """Path of the C compiler to use, or None when there is none.

    The one compiler lookup of auvsym (the JIT cache here and the ``auvsym codegen`` build).
    An explicit ``cc`` wins, then ``AUVSYM_CC``, then ``CC`` (a value that does not resolve to
    an executable means none, which is how tests switch the compiler off), then ``cc``, ``gcc``
    and ``clang`` on ``PATH``.
    """
    if cc:
        return shutil.which(cc)
    for var in ("AUVSYM_CC", "CC"):
        value = os.environ.get(var)
        if value:
            return shutil.which(value)
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def default_flags() -> list[str]:
    """Optimisation flags: ``$AUVSYM_CFLAGS`` split like a shell would, else ``["-O2"]``."""
    env = os.environ.get("AUVSYM_CFLAGS")
    return shlex.split(env) if env is not None else ["-O2"]


def flags_for(source: str, hot: bool = False) -> list[str]:
    """The flags a source is built with by default: ``$AUVSYM_CFLAGS`` when set (it always
    wins), else ``-O2``, or ``-O0`` from :data:`LARGE_SOURCE` characters on unless ``hot`` (code
    whose speed matters more than its compile time: the simulator's right-hand sides and
    sampled loop ask for it)."""
    if os.environ.get("AUVSYM_CFLAGS") is not None:
        return default_flags()
    return ["-O0"] if len(source) >= LARGE_SOURCE and not hot else ["-O2"]


_probed: dict[str, list[str]] = {}


def _pic_flags(cc: str) -> list[str]:
    """Flags of every shared-library build: ``-fPIC``, and ``-fno-semantic-interposition``
    when the compiler takes it (gcc >= 5, clang >= 11). Without it gcc may not inline the
    helpers CasADi defines with external linkage (``casadi_sq``, ``casadi_sign``): each call
    goes through the PLT (measured: 20 % of the sampled-data loop's time)."""
    hit = _probed.get(cc)
    if hit is None:
        extra = "-fno-semantic-interposition"
        with tempfile.TemporaryDirectory(prefix="auvsym-probe-") as tmp:
            src = Path(tmp) / "probe.c"
            src.write_text("int auvsym_probe(int x) { return x + 1; }\n")
            try:
                ok = subprocess.run([cc, extra, "-fPIC", "-c", str(src), "-o",
                                     str(Path(tmp) / "probe.o")], capture_output=True,
                                    timeout=60).returncode == 0
            except (OSError, subprocess.SubprocessError):
                ok = False
        hit = _probed[cc] = ["-fPIC", *([extra] if ok else [])]
    return hit


@dataclass(frozen=True)
class GeneratedSource:
    """C source of a set of Functions.

    Attributes
    ----------
    name : str
        Base name of the library (a C identifier).
    source : str
        The generated C file.
    functions : tuple of str
        Names of the Functions in the file, loadable with :func:`load`.
    """

    name: str
    source: str
    functions: tuple[str, ...]

    @property
    def source_hash(self) -> str:
        return hashlib.sha256(self.source.encode()).hexdigest()


@dataclass(frozen=True)
class BuiltLibrary:
    """A compiled shared library in the cache.

    Attributes
    ----------
    path : Path
        The library file.
    key : str
        SHA-256 of source, CasADi version, compiler and flags (the folder name holds its head).
    rebuilt : bool
        True when this call compiled it, False when the cache already held it.
    seconds : float
        Compile time of this call (0 for a cache hit).
    functions : tuple of str
    manifest : dict
    """

    path: Path
    key: str
    rebuilt: bool
    seconds: float
    functions: tuple[str, ...]
    manifest: dict = field(default_factory=dict)


@dataclass
class CompiledFunctions:
    """Functions ready to call, compiled or (fallback) on the CasADi virtual machine.

    Attributes
    ----------
    functions : dict of str -> casadi.Function
    compiled : bool
        False when the fallback to the virtual machine was taken.
    library : BuiltLibrary or None
    message : str
        Why the fallback was taken, or where the library is.
    seconds : float
        Wall time of generate + build + load.
    """

    functions: dict
    compiled: bool
    library: BuiltLibrary | None
    message: str
    seconds: float

    def __getitem__(self, name: str) -> ca.Function:
        return self.functions[name]


def generate(functions, name: str, options: dict | None = None) -> GeneratedSource:
    """Generate the C source of ``functions`` (and nothing else) as one file.

    Parameters
    ----------
    functions : sequence of casadi.Function
        Derivative functions CasADi should find through ``casadi.external`` must be included
        under their CasADi names (e.g. ``f.forward(1)`` is ``fwd1_<name>``).
    name : str
        Library base name, a C identifier.
    options : dict, optional
        Extra ``casadi.CodeGenerator`` options.
    """
    if not name.isidentifier():
        raise CodegenError(f"codegen.generate: `name` must be a C identifier; received {name!r}")
    opts = {"with_header": False}
    opts.update(options or {})
    cg = ca.CodeGenerator(f"{name}.c", opts)
    names = []
    for f in functions:
        cg.add(f)
        names.append(f.name())
    with tempfile.TemporaryDirectory(prefix="auvsym-gen-") as tmp:
        cg.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
    return GeneratedSource(name=name, source=source, functions=tuple(names))


def _key(gen: GeneratedSource, cc: str, flags: list[str]) -> str:
    h = hashlib.sha256()
    version = ca.__version__  # type: ignore[attr-defined]  # not in CasADi's stubs
    for part in (f"format {CACHE_FORMAT}", f"casadi {version}", f"cc {cc}",
                 "flags " + " ".join(flags), gen.source):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _write_atomic(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _read_manifest(folder: Path) -> dict | None:
    try:
        return json.loads((folder / "manifest.json").read_text())
    except (OSError, ValueError):
        return None


def build(gen: GeneratedSource, cc: str | None = None, flags: list[str] | None = None,
          cache: Path | str | None = None, hot: bool = False) -> BuiltLibrary:
    """Compile ``gen`` into the cache, or reuse the library a matching manifest names.

    ``flags`` default: :func:`flags_for` the source (``hot`` passed on).

    Raises
    ------
    CodegenError
        No compiler, or the compiler failed (its last output lines are in the message).
    """
    cc = cc or find_compiler()
    if not cc:
        raise CodegenError("codegen.build: no C compiler found (set `AUVSYM_CC` or `CC`, or "
                           "install gcc); use the virtual machine instead (--no-compile)")
    flags = flags_for(gen.source, hot) if flags is None else list(flags)
    key = _key(gen, cc, flags)
    folder = Path(cache) if cache is not None else cache_dir()
    folder = folder / f"{gen.name}-{key[:16]}"
    lib = folder / f"lib{gen.name}{_LIB_SUFFIX}"
    manifest = _read_manifest(folder)
    if manifest is not None and manifest.get("key") == key and lib.is_file():
        return BuiltLibrary(lib, key, False, 0.0, gen.functions, manifest)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CodegenError(f"codegen.build: cannot create the cache directory `{folder}`: "
                           f"{exc}; set `AUVSYM_CACHE` to a writable directory") from None
    src = folder / f"{gen.name}.c"
    _write_atomic(src, gen.source.encode())
    fd, tmp_lib = tempfile.mkstemp(dir=folder, prefix=f".lib{gen.name}.", suffix=".tmp")
    os.close(fd)
    cmd = [cc, *_pic_flags(cc), *flags, "-shared", str(src), "-o", tmp_lib, "-lm"]
    start = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        Path(tmp_lib).unlink(missing_ok=True)
        raise CodegenError(f"codegen.build: cannot run the C compiler `{cc}`: {exc}") from None
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        Path(tmp_lib).unlink(missing_ok=True)
        tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-8:])
        raise CodegenError(f"codegen.build: `{' '.join(cmd)}` failed with status "
                           f"{proc.returncode}:\n{tail}")
    os.replace(tmp_lib, lib)
    manifest = {
        "format": CACHE_FORMAT,
        "key": key,
        "name": gen.name,
        "library": lib.name,
        "source_sha256": gen.source_hash,
        "casadi_version": ca.__version__,  # type: ignore[attr-defined]  # not in CasADi's stubs
        "compiler": cc,
        "flags": flags,
        "command": cmd,
        "functions": list(gen.functions),
        "compile_seconds": seconds,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    _write_atomic(folder / "manifest.json", json.dumps(manifest, indent=2).encode())
    return BuiltLibrary(lib, key, True, seconds, gen.functions, manifest)


def load(built: BuiltLibrary, names=None, options: dict | None = None) -> dict:
    """``casadi.external`` for each name (default: every Function in the library)."""
    out = {}
    for name in names or built.functions:
        try:
            out[name] = ca.external(name, str(built.path), dict(options or {}))
        except RuntimeError as exc:
            raise CodegenError(f"codegen.load: cannot load `{name}` from `{built.path}`: "
                               f"{str(exc).splitlines()[-1]}") from None
    return out


def compile_functions(functions, name: str, *, compile: bool = True, flags=None, cache=None,
                      load_names=None, hot: bool = False) -> CompiledFunctions:
    """Generate, build (or reuse) and load ``functions``; the VM when there is no compiler.

    Parameters
    ----------
    functions : sequence of casadi.Function
        Everything the library must hold, derivatives included.
    name : str
        Library base name.
    compile : bool, optional
        False: skip compilation and use the virtual machine (no warning).
    flags, cache : optional
        Compiler flags and cache directory (defaults: :func:`default_flags`, :func:`cache_dir`).
    load_names : sequence of str, optional
        Which Functions to return (default: all); derivatives stay reachable through them.
    hot : bool, optional
        Build at ``-O2`` whatever the size (:func:`flags_for`): for code run many times.

    Returns
    -------
    CompiledFunctions
        ``functions`` maps each name to a ``casadi.external`` or, in the fallback, to the
        original Function.
    """
    global _warned_no_compiler
    start = time.perf_counter()
    by_name = {f.name(): f for f in functions}
    wanted = list(load_names or by_name)
    vm = {n: by_name[n] for n in wanted}
    if not compile:
        return CompiledFunctions(vm, False, None, "virtual machine (compilation switched off)",
                                 time.perf_counter() - start)
    cc = find_compiler()
    if cc is None:
        msg = ("no C compiler found (AUVSYM_CC / CC / cc / gcc / clang): running the CasADi "
               "virtual machine instead, several times slower; install gcc for the compiled "
               "path")
        if not _warned_no_compiler:
            warnings.warn(msg, CompilerWarning, stacklevel=2)
            _warned_no_compiler = True
        return CompiledFunctions(vm, False, None, msg, time.perf_counter() - start)
    gen = generate(functions, name)
    built = build(gen, cc=cc, flags=flags, cache=cache, hot=hot)
    loaded = load(built, wanted)
    where = "reused" if not built.rebuilt else f"compiled in {built.seconds:.2f} s"
    return CompiledFunctions(loaded, True, built, f"{built.path} ({where})",
                             time.perf_counter() - start)


def compile_many(jobs, *, compile: bool = True, flags=None, cache=None,
                 workers: int | None = None, hot: bool = False) -> list[CompiledFunctions]:
    """:func:`compile_functions` for several libraries, their compilers run side by side.

    Parameters
    ----------
    jobs : sequence of (functions, name) or (functions, name, load_names)
        One library each, as the arguments of :func:`compile_functions`.
    compile, flags, cache, hot :
        As for :func:`compile_functions` (the same for every job).
    workers : int, optional
        Compiler processes at once; default the number of CPUs.

    Returns
    -------
    list of CompiledFunctions
        In the order of ``jobs``. The sources are generated one after the other (CasADi), the
        cache misses compiled concurrently (a thread per compiler process), then loaded; a job
        whose key is in the cache is only loaded. The first compiler failure is raised after
        every build has finished.
    """
    global _warned_no_compiler
    from concurrent.futures import ThreadPoolExecutor

    start = time.perf_counter()
    specs = []
    for job in jobs:
        functions, name, *rest = job
        specs.append((list(functions), name, rest[0] if rest else None))
    cc = find_compiler() if compile else None
    if cc is None:
        if compile and not _warned_no_compiler and specs:
            warnings.warn("no C compiler found (AUVSYM_CC / CC / cc / gcc / clang): running the "
                          "CasADi virtual machine instead, several times slower; install gcc "
                          "for the compiled path", CompilerWarning, stacklevel=2)
            _warned_no_compiler = True
        return [compile_functions(fs, name, compile=False, load_names=names)
                for fs, name, names in specs]
    gens = [generate(fs, name) for fs, name, _ in specs]
    n = max(1, min(len(gens), workers or os.cpu_count() or 1))
    with ThreadPoolExecutor(max_workers=n) as pool:
        futures = [pool.submit(build, g, cc, flags, cache, hot) for g in gens]
        outcomes: list[BuiltLibrary | CodegenError] = []
        for fut in futures:
            try:
                outcomes.append(fut.result())
            except CodegenError as exc:
                outcomes.append(exc)
    for o in outcomes:
        if isinstance(o, CodegenError):
            raise o
    out = []
    for (fs, _name, names), built in zip(specs, outcomes, strict=True):
        assert isinstance(built, BuiltLibrary)
        wanted = list(names or [f.name() for f in fs])
        where = "reused" if not built.rebuilt else f"compiled in {built.seconds:.2f} s"
        out.append(CompiledFunctions(load(built, wanted), True, built, f"{built.path} ({where})",
                                     time.perf_counter() - start))
    return out


def manifest_dict(built: BuiltLibrary | None) -> dict | None:
    """JSON-ready description of a library, for summaries."""
    if built is None:
        return None
    d = asdict(built)
    d["path"] = str(built.path)
    return d
