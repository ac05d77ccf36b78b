"""
Every code block of README.md and docs/**/*.md (and the ``.. code-block::`` blocks of docs/**/*.rst and of MyST
```{eval-rst} blocks) runs (Python) or names something that exists (shell).

- ```python blocks run in-process, each in a fresh namespace and a temporary working directory, at a miniature
  budget: ``learn()`` is capped at :data:`LEARN_CAP` steps (and :data:`GRADIENT_STEPS_CAP` gradient steps per
  round), evaluations at :data:`EVAL_EPISODES_CAP` episodes and replay buffers at :data:`BUFFER_CAP` transitions.
  Blocks must be self-contained (imports included); one that needs a GPU should say ``device="auto"``.
- ```bash / ```shell blocks: each ``sb3-bdqn-train`` / ``python train.py`` / ``sb3-bdqn-enjoy`` / ``python -m ...`` /
  ``python <file>.py`` / ``bash <file>`` / ``<path>/<script>`` / ``make <target>`` / ``pip install .[extras]`` /
  ``python -c`` command must refer to a console script, module, file, target, extra or importable name that exists;
  the project's and the zoo's command-line parsers must accept its flags (the parser is run and stopped right after
  parsing), and a train command's ``--algo`` / ``--env`` must have a preset.

Test ids are ``<file>:<line>`` of the block's opening fence; failures name the line of the command.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import inspect
import re
import runpy
import shlex
import signal
import sys
import threading
import traceback
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: ``learn(total_timesteps)`` is capped at this many steps
LEARN_CAP = 300
#: off-policy algorithms take at most this many gradient steps per training round during a capped ``learn()``
GRADIENT_STEPS_CAP = 4
#: ``evaluate_policy(n_eval_episodes)`` is capped at this many episodes
EVAL_EPISODES_CAP = 2
#: replay buffers hold at most this many transitions (1M Atari frames do not fit a test machine)
BUFFER_CAP = 2_000
#: seconds a Python block may run
BLOCK_TIMEOUT = 120

PYTHON_LANGUAGES = {"python", "py", "python3"}
SHELL_LANGUAGES = {"bash", "shell", "sh", "console", "zsh"}
#: MyST directives whose argument is the language of a code block
CODE_DIRECTIVES = {"{code-block}", "{code}", "{code-cell}", "{sourcecode}"}
FENCE = re.compile(r"^(?P<indent>\s*)(?P<fence>`{3,}|~{3,})\s*(?P<info>.*)$")


@dataclass(frozen=True)
class Block:
    """A fenced code block: its file (relative to the repository), the line of its opening fence, language, text."""

    path: str
    line: int
    language: str
    source: str

    @property
    def id(self) -> str:
        return f"{self.path}:{self.line}"


def doc_files() -> list[Path]:
    """README.md and every Markdown / reST page under docs/ (not build outputs or hidden / underscore folders)."""
    pages = sorted(
        path
        for suffix in ("*.md", "*.rst")
        for path in (ROOT / "docs").rglob(suffix)
        if not any(part.startswith(("_", ".")) for part in path.relative_to(ROOT / "docs").parts)
    )
    return [path for path in [ROOT / "README.md", *pages] if path.is_file()]


RST_CODE = re.compile(r"^(?P<indent>\s*)\.\. (?:code-block|code|sourcecode)::\s*(?P<language>\S*)\s*$")


def extract_rst_blocks(text: str, path: str, first_line: int = 1) -> Iterator[Block]:
    """
    The ``.. code-block:: <language>`` blocks of reST text (a .rst page or a MyST ```{eval-rst} block).

    :param first_line: the file line of the text's first line
    """
    lines = text.splitlines()
    for index, line in enumerate(lines):
        match = RST_CODE.match(line)
        if match is None:
            continue
        indent = len(match["indent"])
        body: list[str] = []
        for following in lines[index + 1 :]:
            if following.strip() and len(following) - len(following.lstrip()) <= indent:
                break
            body.append(following)
        content = [row for row in body if not re.match(r"^\s*:[\w-]+:", row)] if body else []
        depth = min((len(row) - len(row.lstrip()) for row in content if row.strip()), default=0)
        source = "\n".join(row[depth:] for row in content).strip("\n") + "\n"
        yield Block(path, first_line + index, match["language"].lower(), source)


def extract_blocks(text: str, path: str) -> Iterator[Block]:
    """
    The fenced code blocks of a Markdown / MyST page, with the 1-based line of each opening fence.

    A block closes at a fence of the same character, at least as long, with no info string (CommonMark), so that
    blocks nested in a 4-backtick fence stay inside it. MyST's ```{code-block} python is a Python block (its
    ``:option:`` lines are dropped); ```{eval-rst}, ```{toctree} etc. are returned with their directive as language.
    """
    lines = text.splitlines()
    index = 0
    while index < len(lines):
        match = FENCE.match(lines[index])
        if match is None:
            index += 1
            continue
        fence, indent = match["fence"], len(match["indent"])
        words = match["info"].strip().split()
        language = words[0].lower() if words else ""
        if language in CODE_DIRECTIVES:
            language = words[1].lower() if len(words) > 1 else ""
        start = index
        body: list[str] = []
        index += 1
        while index < len(lines):
            closing = FENCE.match(lines[index])
            if (
                closing is not None
                and closing["fence"][0] == fence[0]
                and len(closing["fence"]) >= len(fence)
                and not closing["info"].strip()
            ):
                break
            line = lines[index]
            body.append(line[indent:] if line[:indent].strip() == "" else line.lstrip())
            index += 1
        index += 1
        if words and words[0].lower() in CODE_DIRECTIVES:
            while body and re.match(r"^:[\w-]+:", body[0]):
                body.pop(0)
        yield Block(path, start + 1, language, "\n".join(body) + "\n")


def all_blocks() -> list[Block]:
    blocks: list[Block] = []
    for file in doc_files():
        text, path = file.read_text(encoding="utf-8"), str(file.relative_to(ROOT))
        if file.suffix == ".rst":
            blocks.extend(extract_rst_blocks(text, path))
            continue
        for block in extract_blocks(text, path):
            blocks.append(block)
            if block.language == "{eval-rst}":
                blocks.extend(extract_rst_blocks(block.source, path, first_line=block.line + 1))
    return blocks


BLOCKS = all_blocks()
PYTHON_BLOCKS = [block for block in BLOCKS if block.language in PYTHON_LANGUAGES]
SHELL_BLOCKS = [block for block in BLOCKS if block.language in SHELL_LANGUAGES]


# ---------------------------------------------------------------------------------------------------------------------
# Python blocks


def capped(function: Callable, argument: str, cap: int) -> Callable:
    """``function`` with its argument ``argument`` (positional or keyword) capped at ``cap``."""
    signature = inspect.signature(function)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        bound = signature.bind(*args, **kwargs)
        if argument in bound.arguments:
            bound.arguments[argument] = min(int(bound.arguments[argument]), cap)
        return function(*bound.args, **bound.kwargs)

    wrapper.__wrapped__ = function  # type: ignore[attr-defined]
    return wrapper


def miniature_learn(learn: Callable) -> Callable:
    """``learn`` capped at :data:`LEARN_CAP` steps and, while it runs, :data:`GRADIENT_STEPS_CAP` gradient steps per round."""
    capped_learn = capped(learn, "total_timesteps", LEARN_CAP)

    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        gradient_steps = getattr(self, "gradient_steps", None)  # off-policy only; -1 (as many as env steps) kept
        if isinstance(gradient_steps, int) and gradient_steps > GRADIENT_STEPS_CAP:
            self.gradient_steps = GRADIENT_STEPS_CAP
        try:
            return capped_learn(self, *args, **kwargs)
        finally:
            if gradient_steps is not None:
                self.gradient_steps = gradient_steps

    return wrapper


@pytest.fixture
def miniature_budget(monkeypatch):
    """Cap ``learn()``, ``evaluate_policy`` and replay buffers wherever the libraries define or import them."""
    import stable_baselines3.common.callbacks as callbacks
    import stable_baselines3.common.evaluation as evaluation
    from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    for algorithm in (OffPolicyAlgorithm, OnPolicyAlgorithm):
        monkeypatch.setattr(algorithm, "learn", miniature_learn(algorithm.learn))
    evaluate = capped(evaluation.evaluate_policy, "n_eval_episodes", EVAL_EPISODES_CAP)
    for module in (evaluation, callbacks):
        monkeypatch.setattr(module, "evaluate_policy", evaluate)

    # Replay buffers (their subclasses call these through super()); rollout buffers keep their size (n_steps)
    for buffer_class in (ReplayBuffer, DictReplayBuffer):
        monkeypatch.setattr(buffer_class, "__init__", capped(buffer_class.__init__, "buffer_size", BUFFER_CAP))


class BlockTimeout(Exception):
    pass


def _raise_timeout(signum: int, frame: Any) -> None:
    raise BlockTimeout(f"ran for more than {BLOCK_TIMEOUT} s at the miniature budget")


def block_traceback(block: Block) -> str:
    """The traceback from the block's own frames on (the harness's frames left out)."""
    lines = traceback.format_exc().splitlines()
    for index, line in enumerate(lines):
        if f'File "{block.path}"' in line:
            return "\n".join(["Traceback (most recent call last):", *lines[index:]])
    return "\n".join(lines)


#: Atari ids: gymnasium knows them only after ``import ale_py``
ATARI_ID = re.compile(r"\b\w+NoFrameskip-v[04]\b|\bALE/\w+")


@pytest.mark.parametrize("block", PYTHON_BLOCKS, ids=lambda block: block.id)
def test_python_block_runs(block: Block, miniature_budget, tmp_path, monkeypatch, capsys):
    atari = ATARI_ID.search(block.source)
    if atari and not re.search(r"^\s*(import ale_py|from ale_py import)", block.source, flags=re.MULTILINE):
        # In this process another test may have imported ale_py already; a reader's fresh interpreter has not
        pytest.fail(
            f"{block.id}: the block uses the Atari id {atari[0]!r} but does not `import ale_py` (gymnasium only knows "
            "the ALE's ids after it: `import ale_py; gym.register_envs(ale_py)`)",
            pytrace=False,
        )
    monkeypatch.chdir(tmp_path)  # files the block saves land in tmp_path
    # Padded so that tracebacks give the page's own line numbers (the block's first line follows its fence)
    code = compile("\n" * block.line + block.source, block.path, "exec")
    namespace: dict[str, Any] = {"__name__": "__main__"}
    timed = threading.current_thread() is threading.main_thread()  # signals only reach the main thread
    if timed:
        previous = signal.signal(signal.SIGALRM, _raise_timeout)
        signal.alarm(BLOCK_TIMEOUT)
    failure = None
    try:
        exec(code, namespace)
    except Exception as error:
        failure = (
            f"{block.id}: the ```python block starting here raised {type(error).__name__}: {error}\n"
            f"(run at a miniature budget: learn() <= {LEARN_CAP} steps, evaluations <= {EVAL_EPISODES_CAP} "
            f"episodes, replay buffers <= {BUFFER_CAP}; a block must be self-contained and, when it needs a GPU, "
            f'use device="auto")\n{block_traceback(block)}'
        )
    finally:
        if timed:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous)
    if failure is not None:
        pytest.fail(failure, pytrace=False)


# ---------------------------------------------------------------------------------------------------------------------
# Shell blocks


@dataclass(frozen=True)
class Command:
    line: int
    words: list[str]


#: Tokens that separate two commands on one line
SEPARATORS = {"&&", "||", ";", "|", "&", "(", ")", ";;", "|&"}
#: Words that run the command that follows them
PREFIXES = {"time", "nohup", "nice", "exec", "sudo", "env", "command"}


def shell_commands(block: Block) -> Iterator[Command]:
    """The commands of a shell block: continuation lines joined, comments, prompts and ``VAR=value`` dropped."""
    lines = block.source.splitlines()
    index = 0
    while index < len(lines):
        first = index
        text = lines[index]
        while text.endswith("\\") and index + 1 < len(lines):
            index += 1
            text = text[:-1] + " " + lines[index]
        index += 1
        text = re.sub(r"^\s*[$>] ", "", text)
        lexer = shlex.shlex(text, posix=True, punctuation_chars=True)
        lexer.whitespace_split = True
        lexer.commenters = "#"
        try:
            tokens = list(lexer)
        except ValueError:  # unbalanced quotes: not a command line (e.g. an output line)
            continue
        words: list[str] = []
        for token in [*tokens, ";"]:
            if token in SEPARATORS:
                while words and (re.match(r"^[A-Za-z_]\w*=", words[0]) or words[0] in PREFIXES):
                    words.pop(0)
                if words:
                    yield Command(block.line + 1 + first, words)
                words = []
            else:
                words.append(token)


class Parsed(Exception):
    """Raised by the patched ``ArgumentParser.parse_args`` once a command line parsed: nothing runs after it."""

    def __init__(self, namespace: argparse.Namespace) -> None:
        super().__init__("parsed")
        self.namespace = namespace


def parse_only(run: Callable[[], Any], monkeypatch) -> argparse.Namespace:
    """
    Run ``run`` (a program's entry point) until its first ``ArgumentParser.parse_args`` returns, then stop it.

    :return: the parsed arguments
    :raises AssertionError: with argparse's message when the parser refuses the flags, or when the program never
        parses its arguments
    """
    original = argparse.ArgumentParser.parse_args

    def parse_and_stop(self: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> argparse.Namespace:
        raise Parsed(original(self, *args, **kwargs))

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_and_stop)
    try:
        run()
    except Parsed as parsed:
        return parsed.namespace
    except SystemExit as error:
        raise AssertionError(f"its command-line parser refused the arguments (exit status {error.code})") from None
    finally:
        monkeypatch.setattr(argparse.ArgumentParser, "parse_args", original)
    raise AssertionError("it never parsed its arguments (no ArgumentParser.parse_args call)")


def run_script(path: Path, args: list[str], monkeypatch) -> Callable[[], Any]:
    def run() -> Any:
        monkeypatch.setattr(sys, "argv", [str(path), *args])
        return runpy.run_path(str(path), run_name="__main__")

    return run


def run_module(module: str, args: list[str], monkeypatch) -> Callable[[], Any]:
    def run() -> Any:
        monkeypatch.setattr(sys, "argv", [module, *args])
        with warnings.catch_warnings():
            # runpy warns when the module was imported before (e.g. by an earlier check): harmless here
            warnings.filterwarnings("ignore", message=".*found in sys.modules", category=RuntimeWarning)
            return runpy.run_module(module, run_name="__main__", alter_sys=True)

    return run


def ensure(condition: bool, message: str) -> None:
    """``assert`` without pytest's rewriting (whose introspection would bury the message)."""
    if not condition:
        raise AssertionError(message)


def check_train_preset(namespace: argparse.Namespace) -> None:
    """A train command's ``--algo`` / ``--env`` must have a preset (the project's file, else the zoo's)."""
    import gymnasium as gym
    import rl_zoo3
    import yaml

    from sb3_bdqn.zoo import default_conf_file, preset_section
    from sb3_bdqn.zoo.registration import register_envs

    register_envs(namespace.env)
    ensure(namespace.env in gym.registry, f"--env {namespace.env} is not a registered environment id")
    conf = namespace.conf_file
    if conf is None:
        conf = default_conf_file(namespace.algo, namespace.env) or (
            Path(rl_zoo3.__file__).parent / "hyperparams" / f"{namespace.algo}.yml"
        )
    conf = Path(conf)
    if not conf.is_absolute():
        conf = ROOT / conf
    ensure(conf.is_file(), f"the hyperparameter file {conf} does not exist")
    if conf.suffix in (".yml", ".yaml"):
        try:
            preset_section(yaml.safe_load(conf.read_text()), namespace.env, source=conf)
        except ValueError as error:
            raise AssertionError(f"no preset for --algo {namespace.algo} --env {namespace.env}: {error}") from None


def project_file(word: str) -> Path:
    path = Path(word)
    return path if path.is_absolute() else ROOT / path


def check_imports(code: str) -> None:
    """Run only the import statements of ``code`` (``python -c``): the modules and names it imports must exist."""
    try:
        tree = ast.parse(code)
    except SyntaxError as error:
        raise AssertionError(f"python -c: invalid Python ({error})") from None
    imports: list[ast.stmt] = [node for node in ast.walk(tree) if isinstance(node, ast.Import | ast.ImportFrom)]
    try:
        exec(compile(ast.Module(body=imports, type_ignores=[]), "<python -c>", "exec"), {})
    except ImportError as error:
        raise AssertionError(f"python -c: {error}") from None


def check_python(args: list[str], monkeypatch) -> None:
    """``python -m module ...``, ``python file.py ...`` or ``python -c code``."""
    if not args or args[0] == "-":
        return
    if args[0] == "-c":
        ensure(len(args) > 1, "python -c without code")
        check_imports(args[1])
        return
    if args[0] == "-m":
        ensure(len(args) > 1, "python -m without a module")
        module, rest = args[1], args[2:]
        if module in ("pip", "pytest", "venv", "build", "twine", "ruff", "mypy", "sphinx"):
            return
        ensure(importlib.util.find_spec(module) is not None, f"no module named {module!r}")
        if module == "sb3_bdqn.zoo.train":
            check_train(rest, monkeypatch)
            return
        spec = importlib.util.find_spec(module)
        origin = spec.origin if spec is not None else None
        if origin and origin.endswith(".py") and "parse_args(" in Path(origin).read_text():
            parse_only(run_module(module, rest, monkeypatch), monkeypatch)
        return
    path = project_file(args[0])
    ensure(path.is_file(), f"{args[0]} does not exist (relative to the repository root)")
    name = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)
    if name == "train.py":
        check_train(args[1:], monkeypatch)
    elif name in ("enjoy.py", "record_video.py"):
        check_enjoy(name.removesuffix(".py"), args[1:], monkeypatch)
    elif path.suffix == ".py" and "parse_args(" in path.read_text():
        parse_only(run_script(path, args[1:], monkeypatch), monkeypatch)


def check_train(args: list[str], monkeypatch) -> None:
    from sb3_bdqn.zoo import train_main

    namespace = parse_only(lambda: train_main(args), monkeypatch)
    check_train_preset(namespace)


def check_enjoy(program: str, args: list[str], monkeypatch) -> None:
    from sb3_bdqn.zoo import enjoy_main, record_video_main

    main = enjoy_main if program == "enjoy" else record_video_main
    parse_only(lambda: main(args), monkeypatch)


def make_targets() -> set[str]:
    makefile = ROOT / "Makefile"
    if not makefile.is_file():
        return set()
    return set(re.findall(r"^([A-Za-z0-9_.-]+)\s*:(?!=)", makefile.read_text(), flags=re.MULTILINE))


def check_pip_extras(args: list[str]) -> None:
    """``pip install [-e] .[extra,...]``: the package must declare those extras."""
    import tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"].get("optional-dependencies", {})
    for arg in args:
        match = re.fullmatch(r"(?:\.|sb3[-_]bdqn)\[([\w,\s-]+)\]", arg)
        if match:
            missing = sorted({extra.strip() for extra in match[1].split(",")} - set(extras))
            ensure(not missing, f"pyproject.toml declares no extra {', '.join(missing)} (it has {', '.join(extras)})")


def check_command(words: list[str], monkeypatch) -> bool:
    """
    Check one command; return False for commands this test does not know (left alone).

    :raises AssertionError: naming what does not exist or what the parser refused
    """
    program, args = Path(words[0]).name, words[1:]
    if program == "sb3-bdqn-train":
        check_train(args, monkeypatch)
    elif program in ("sb3-bdqn-enjoy", "sb3-bdqn-record-video"):
        check_enjoy("enjoy" if program == "sb3-bdqn-enjoy" else "record_video", args, monkeypatch)
    elif program.startswith("sb3-bdqn"):
        raise AssertionError(f"{program} is not a console script of the package (sb3-bdqn-train / -enjoy / -record-video)")
    elif re.fullmatch(r"python(3(\.\d+)?)?", program):
        check_python(args, monkeypatch)
    elif program in ("bash", "sh") and args and not args[0].startswith("-"):
        path = project_file(args[0])
        ensure(path.is_file(), f"{args[0]} does not exist (relative to the repository root)")
    elif "/" in words[0] and not Path(words[0]).is_absolute():  # a script run by its path
        ensure(project_file(words[0]).is_file(), f"{words[0]} does not exist (relative to the repository root)")
    elif program in ("pip", "pip3") and args[:1] == ["install"]:
        check_pip_extras(args[1:])
    elif program == "make":
        targets = [arg for arg in args if not arg.startswith("-") and "=" not in arg]
        missing = sorted(set(targets) - make_targets())
        ensure(not missing, f"the Makefile has no target {', '.join(missing)}")
    else:
        return False
    return True


@pytest.mark.parametrize("block", SHELL_BLOCKS, ids=lambda block: block.id)
def test_shell_block_commands_exist(block: Block, monkeypatch, tmp_path, capsys):
    monkeypatch.chdir(ROOT)  # paths in the docs are relative to the repository root
    failures = []
    for command in shell_commands(block):
        try:
            check_command(command.words, monkeypatch)
        except AssertionError as error:
            failures.append(f"{block.path}:{command.line}: `{shlex.join(command.words)}`: {error}")
    if failures:
        captured = capsys.readouterr()
        detail = "\n".join(line for line in captured.err.splitlines() if line.strip())[-3000:]
        pytest.fail("\n".join(failures) + (f"\n--- parser output ---\n{detail}" if detail else ""), pytrace=False)


#: Docstring lines that are commands (the example scripts show how to run them)
DOCSTRING_COMMAND = re.compile(r"^\s*(python3? |sb3-bdqn-|bash |make )")


def docstring_commands(path: Path) -> Iterator[Command]:
    """The command lines of a script's module docstring, with their line in the file."""
    tree = ast.parse(path.read_text())
    first = tree.body[0] if tree.body else None
    if not (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str)):
        return
    for offset, line in enumerate(first.value.value.splitlines()):
        if DOCSTRING_COMMAND.match(line):
            yield from shell_commands(Block(str(path.relative_to(ROOT)), first.lineno + offset - 1, "bash", line + "\n"))


@pytest.mark.parametrize("script", sorted((ROOT / "examples").glob("*.py")), ids=lambda path: path.name)
def test_example_docstring_commands_exist(script: Path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    failures = []
    for command in docstring_commands(script):
        try:
            check_command(command.words, monkeypatch)
        except AssertionError as error:
            failures.append(f"examples/{script.name}:{command.line}: `{shlex.join(command.words)}`: {error}")
    if failures:
        detail = "\n".join(line for line in capsys.readouterr().err.splitlines() if line.strip())[-3000:]
        pytest.fail("\n".join(failures) + (f"\n--- parser output ---\n{detail}" if detail else ""), pytrace=False)


# ---------------------------------------------------------------------------------------------------------------------
# The harness itself


def test_extract_blocks_reads_myst_pages():
    page = "\n".join(
        [
            "# Title",  # 1
            "```python",  # 2
            "print(1)",
            "```",
            "````markdown",  # 5
            "```python",
            "not a block of its own",
            "```",
            "````",
            "```{eval-rst}",  # 10
            ".. autoclass:: sb3_bdqn.BDQN",
            "```",
            "```{code-block} python",  # 13
            ":caption: example",
            "x = 2",
            "```",
            "- item",
            "  ```bash",  # 18
            "  make test",
            "  ```",
        ]
    )
    blocks = list(extract_blocks(page, "page.md"))
    assert [(block.line, block.language) for block in blocks] == [
        (2, "python"),
        (5, "markdown"),
        (10, "{eval-rst}"),
        (13, "python"),
        (18, "bash"),
    ]
    assert blocks[0].source == "print(1)\n"
    assert blocks[3].source == "x = 2\n"
    assert blocks[4].source == "make test\n"


def test_extract_rst_blocks():
    page = "\n".join(
        [
            "Title",  # 1
            "-----",
            ".. code-block:: python",  # 3
            "   :caption: example",
            "",
            "   import math",
            "",
            "   print(math.pi)",
            "",
            "After the block.",  # 10
            "  .. code-block:: bash",  # 11
            "",
            "     make test",
        ]
    )
    blocks = list(extract_rst_blocks(page, "page.rst", first_line=1))
    assert [(block.line, block.language) for block in blocks] == [(3, "python"), (11, "bash")]
    assert blocks[0].source == "import math\n\nprint(math.pi)\n"
    assert blocks[1].source == "make test\n"


def test_shell_commands_split_lines_and_drop_comments():
    block = Block(
        "page.md",
        1,
        "bash",
        "OUT=runs  # a variable\n"
        "OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos bdqn \\\n"
        "    --seeds 0 1 &   # in the background\n"
        "$ make test && sb3-bdqn-train --algo bdqn --env CartPole-v1\n",
    )
    commands = list(shell_commands(block))
    assert [(command.line, command.words[0]) for command in commands] == [
        (3, "python"),
        (5, "make"),
        (5, "sb3-bdqn-train"),
    ]
    assert commands[0].words == ["python", "-m", "sb3_bdqn.zoo.benchmark", "--algos", "bdqn", "--seeds", "0", "1"]


def test_shell_checks_catch_what_does_not_exist(monkeypatch):
    monkeypatch.chdir(ROOT)
    assert check_command(["sb3-bdqn-train", "--algo", "bdqn", "--env", "CartPole-v1", "-n", "1000"], monkeypatch)
    assert not check_command(["optuna", "create-study"], monkeypatch)
    assert check_command(["pip", "install", "-e", ".[zoo,test]"], monkeypatch)
    assert check_command(["python", "-c", "from sb3_bdqn import BDQN; raise SystemExit('not run')"], monkeypatch)
    for words, message in [
        (["sb3-bdqn-train", "--algo", "bdqn", "--env", "CartPole-v1", "--no-such-flag"], "refused"),
        (["sb3-bdqn-train", "--algo", "su", "--env", "NoSuchEnv-v0"], "not a registered"),
        (
            ["python", "train.py", "--algo", "dqn", "--env", "CartPole-v1", "-conf", "benchmarks/hyperparams/dqn.yml"],
            "no preset",
        ),
        (["python", "train.py", "--algo", "dqn", "--env", "CartPole-v1", "-conf", "no_such.yml"], "does not exist"),
        (["sb3-bdqn-enjoy", "--algo", "bdqn", "--env", "CartPole-v1", "--action-mode", "greedy"], "refused"),
        (["python", "examples/no_such_example.py"], "does not exist"),
        (["python", "examples/deep_sea_exploration.py", "--no-such-flag"], "refused"),
        (["python", "-m", "sb3_bdqn.zoo.no_such_module"], "no module"),
        (["python", "-m", "sb3_bdqn.zoo.benchmark", "--algos", "bdqn", "--no-such-flag"], "refused"),
        (["make", "no-such-target"], "no target"),
        (["benchmarks/no_such_script.sh"], "does not exist"),
        (["pip", "install", "-e", ".[zoo,no-such-extra]"], "no extra no-such-extra"),
        (["python", "-c", "from sb3_bdqn import NoSuchAlgorithm; NoSuchAlgorithm()"], "cannot import name"),
    ]:
        with pytest.raises(AssertionError, match=message):
            check_command(words, monkeypatch)


def test_python_harness_caps_the_budget(miniature_budget, tmp_path, monkeypatch):
    from stable_baselines3 import DQN
    from stable_baselines3.common.evaluation import evaluate_policy

    monkeypatch.chdir(tmp_path)
    model = DQN("MlpPolicy", "CartPole-v1", buffer_size=1_000_000, learning_starts=100, train_freq=100, gradient_steps=50)
    assert model.replay_buffer is not None and model.replay_buffer.buffer_size == BUFFER_CAP
    model.learn(100_000)
    assert model.num_timesteps == LEARN_CAP
    # training rounds at steps 200 and 300, GRADIENT_STEPS_CAP gradient steps each; the setting is restored
    assert model._n_updates == 2 * GRADIENT_STEPS_CAP
    assert model.gradient_steps == 50
    rewards, _ = evaluate_policy(model, model.get_env(), n_eval_episodes=50, return_episode_rewards=True)
    assert len(rewards) == EVAL_EPISODES_CAP
