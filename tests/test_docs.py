"""The documentation says what the code does: README.md and docs/ against the CLI and the tree.

- every long option a page names exists in the `--help` of the command it belongs to:
  on docs/commands/<cmd>.md every option outside another command's example is
  `bakecli <cmd>`'s; everywhere, an option in a `bakecli <cmd> ...` example (a code line or
  an inline code span) is that command's, an option on any other code line fails, and an
  option in prose must be some command's;
- every `bakecli ...` example on a code line (fenced or indented, `\\` continuations
  joined) parses: click parses it as `bakecli` would, without running it, in an empty
  folder that holds the TOML files the page shows (so `--config bake.toml` reads the
  page's own bake.toml, whose keys must be options);
- every module under bakecli/ has a row in docs/architecture.md, and every row names a
  module that exists;
- every relative link and image in README.md and docs/ points at a file that exists, and a
  `#anchor` into a Markdown page at one of its headings.

Each check runs on the real pages and, as a negative control, on a page that breaks it.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import click
import pytest

from bakecli.cli.main import COMMANDS
from bakecli.cli.main import cli as GROUP

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PACKAGE = ROOT / "bakecli"
ARCHITECTURE = DOCS / "architecture.md"


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]


def rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


# ------------------------------------------------------------------------------------------
# the CLI's side: help texts and parsing


def _help_text(cmd: click.Command, name: str, parent: click.Context | None) -> str:
    """`bakecli [name] --help`, unwrapped (a wide formatter), so an option named in a help
    text is never split across lines."""
    ctx = click.Context(cmd, info_name=name, parent=parent, max_content_width=100_000,
                        terminal_width=100_000)
    return cmd.get_help(ctx)


LONG_OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9]*(?:-[a-z0-9]+)*")


def _collect_help() -> dict[str, set[str]]:
    group_ctx = click.Context(GROUP, info_name="bakecli")
    helps = {"": set(LONG_OPTION.findall(_help_text(GROUP, "bakecli", None)))}
    for name in COMMANDS:
        cmd = GROUP.get_command(group_ctx, name)
        assert cmd is not None, name
        helps[name] = set(LONG_OPTION.findall(_help_text(cmd, name, group_ctx)))
    return helps


#: command ("" for the group) -> the long options its --help names.
HELP = _collect_help()
#: The group's options (-v, -q, --version, --help) precede any subcommand.
GROUP_OPTIONS = HELP[""]


def test_help_texts_name_every_declared_option() -> None:
    """The help text read here is the options' own list: every declared (visible) option
    of every command is in it (else the sets below would be checking the wrong text)."""
    group_ctx = click.Context(GROUP, info_name="bakecli")
    for name in COMMANDS:
        cmd = GROUP.get_command(group_ctx, name)
        declared = {o for p in cmd.params if isinstance(p, click.Option) and not p.hidden
                    for o in (*p.opts, *p.secondary_opts) if o.startswith("--")}
        assert declared and declared <= HELP[name], (name, declared - HELP[name])
    assert "--no-such-option" not in HELP["bake"]


def _fill(cmd: click.Command) -> list[str]:
    """Arguments standing for an example's `...`: a value for each required parameter."""
    args: list[str] = []
    for p in cmd.params:
        if not p.required:
            continue
        value = (p.type.choices[0] if isinstance(p.type, click.Choice) else "x")
        if isinstance(p, click.Option):
            args += [p.opts[0], str(value)]
        else:
            args.append(str(value))
    return args


def _remaining(ctx: click.Context) -> list[str]:
    """What the group left for its subcommand (click >= 8.2 keeps it in _protected_args)."""
    protected = getattr(ctx, "_protected_args", None)
    if protected is None:
        protected = ctx.protected_args
    return [*protected, *ctx.args]


def parse_example(words: list[str]) -> str:
    """Parse `bakecli WORDS` as click would, without running it; returns the command name.
    A `...` word stands for the command's required parameters. Raises click's exception
    (NoSuchOption, BadParameter, UsageError for an unknown command, ...) on a bad line;
    a missing file is accepted only where the parameter requires an existing one."""
    with GROUP.make_context("bakecli", list(words), resilient_parsing=False) as group_ctx:
        name, cmd, args = GROUP.resolve_command(group_ctx, _remaining(group_ctx))
        if "..." in args:
            i = args.index("...")
            args = [*args[:i], *_fill(cmd), *args[i + 1:]]
        try:
            with cmd.make_context(name, args, parent=group_ctx, resilient_parsing=False):
                pass
        except click.BadParameter as e:
            if not (isinstance(e.param, click.Parameter) and isinstance(e.param.type, click.Path)
                    and e.param.type.exists):
                raise
    return name


# ------------------------------------------------------------------------------------------
# the pages' side: code lines, inline code, links


@dataclass
class Page:
    path: Path
    text: str
    code: list[str]        # code lines, fenced or indented, continuations joined
    prose: str             # the text without its code blocks
    fenced: list[list[str]]  # each fenced block's lines

    @property
    def spans(self) -> list[str]:
        return re.findall(r"`([^`]+)`", self.prose)


FENCE = re.compile(r"^\s*(```|~~~)")


def read_page(path: Path, text: str | None = None) -> Page:
    text = path.read_text() if text is None else text
    code: list[str] = []
    prose: list[str] = []
    fenced: list[list[str]] = []
    in_fence = False
    previous_blank = True
    in_indented = False
    for line in text.splitlines():
        if FENCE.match(line):
            in_fence = not in_fence
            if in_fence:
                fenced.append([])
            previous_blank = False
            continue
        if in_fence:
            code.append(line)
            fenced[-1].append(line)
            continue
        indented = line.startswith(("    ", "\t")) and line.strip() != ""
        if indented and (previous_blank or in_indented):
            in_indented = True
            code.append(line)
        else:
            in_indented = in_indented and line.strip() == ""
            prose.append(line)
        previous_blank = line.strip() == ""
    joined: list[str] = []
    for line in code:
        if joined and joined[-1].endswith("\\"):
            joined[-1] = joined[-1][:-1] + " " + line.strip()
        else:
            joined.append(line)
    return Page(path, text, joined, "\n".join(prose), fenced)


#: Where a code line runs bakecli: at its start, after a shell prompt, `&&`, `;` or a CI
#: `run:` key; bakecli alone or by a path (.venv/bin/bakecli).
INVOCATION = re.compile(r"(?:^\s*|\$\s+|&&\s*|;\s*|\brun:\s*)(?:[\w./-]*/)?bakecli\s+(.*)$")
#: Code lines or spans that run some other program: their options are not bakecli's.
OTHER_PROGRAM = re.compile(r"^\s*(?:\$\s+)?(?:python3?|pip|make|sh|cmp|touch|/usr/bin/time|"
                           r"[\w./-]+\.(?:py|sh))(?:\s|$)")
SHELL_SEPARATORS = {"&&", "||", ";", "|"}


def invocations(line: str) -> list[list[str]]:
    """The bakecli command lines on one code line, as words (comments dropped)."""
    found = []
    for m in INVOCATION.finditer(line):
        words = []
        for word in shlex.split(m.group(1), comments=True):
            if word in SHELL_SEPARATORS:
                break
            words.append(word)
        found.append(words)
    return found


def command_of(words: list[str]) -> str | None:
    """The subcommand of `bakecli WORDS` (group options skipped), or None."""
    for word in words:
        if word.startswith("-"):
            continue
        return word if word in COMMANDS else None
    return None


def page_command(page: Page) -> str | None:
    """docs/commands/<cmd>.md documents `bakecli <cmd>`."""
    if page.path.parent == DOCS / "commands":
        assert page.path.stem in COMMANDS, f"{rel(page.path)}: no such command"
        return page.path.stem
    return None


def option_problems(page: Page) -> list[str]:
    """Long options the page names that the command they belong to does not have."""
    problems = []
    own = page_command(page)
    everywhere = set().union(*HELP.values())

    def check(options: list[str], cmd: str | None, where: str) -> None:
        allowed = GROUP_OPTIONS | (HELP[cmd] if cmd else set())
        for opt in options:
            if opt not in allowed:
                problems.append(f"{rel(page.path)}: {opt} ({where}) is not in "
                                f"`bakecli {cmd or ''} --help`".replace("  ", " "))

    for line in page.code:
        examples = invocations(line)
        for words in examples:
            check(LONG_OPTION.findall(" ".join(words)), command_of(words),
                  f"example: {line.strip()}")
        rest = INVOCATION.sub("", line) if examples else line
        if not OTHER_PROGRAM.match(rest) and not rest.lstrip().startswith("#"):
            check(LONG_OPTION.findall(rest.split(" #")[0]), own, f"code line: {line.strip()}")
    prose = page.prose
    for span in page.spans:
        words = span.split()
        if OTHER_PROGRAM.match(span):
            prose = prose.replace(f"`{span}`", "")
        elif words and (words[0] == "bakecli" or (words[0] in COMMANDS and len(words) > 1)):
            # `bakecli preview --mode normal`, or `batch -j N`: that command's options
            words = words[1:] if words[0] == "bakecli" else words
            check(LONG_OPTION.findall(span), command_of(words), f"`{span}`")
            prose = prose.replace(f"`{span}`", "")
    if own:
        check(LONG_OPTION.findall(prose), own, "text")
    else:
        for opt in LONG_OPTION.findall(prose):
            if opt not in everywhere:
                problems.append(f"{rel(page.path)}: {opt} is not an option of any command")
    return problems


def example_problems(page: Page, folder: Path) -> list[str]:
    """The bakecli examples on the page's code lines that click does not parse."""
    problems = []
    for block in page.fenced:  # the TOML files the page shows: `# bake.toml: ...`
        m = re.match(r"#\s*([\w.-]+\.toml)\b", block[0].strip()) if block else None
        if m:
            (folder / m.group(1)).write_text("\n".join(block) + "\n")
    for line in page.code:
        for words in invocations(line):
            try:
                parse_example(words)
            except (click.ClickException, click.exceptions.Exit) as e:
                problems.append(f"{rel(page.path)}: `bakecli {shlex.join(words)}`: "
                                f"{type(e).__name__}: {getattr(e, 'message', e)}")
            except Exception as e:  # a callback's failure, e.g. --config's InputError
                problems.append(f"{rel(page.path)}: `bakecli {shlex.join(words)}`: "
                                f"{type(e).__name__}: {e}")
    return problems


def slug(heading: str) -> str:
    """GitHub's anchor for a heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(page: Page) -> set[str]:
    return {slug(m) for m in re.findall(r"^#{1,6}\s+(.*)$", page.prose, re.M)}


LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def link_problems(page: Page) -> list[str]:
    problems = []
    prose = re.sub(r"`[^`]*`", "", page.prose)
    for target in LINK.findall(prose):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        dest = (page.path.parent / path).resolve() if path else page.path
        if not dest.exists():
            problems.append(f"{rel(page.path)}: {target}: {path} does not exist")
        elif anchor and dest.suffix == ".md":
            dest_page = page if dest == page.path else read_page(dest)
            if anchor not in anchors(dest_page):
                problems.append(f"{rel(page.path)}: {target}: no heading #{anchor} in "
                                f"{rel(dest)}")
    return problems


#: The folder of the map-kind modules: each is documented by its page docs/maps/<name>.md
#: (`test_every_map_kind_has_a_page`), not by a row of the architecture page.
KINDS_FOLDER = "maps/kinds/"


def modules() -> list[str]:
    """Every Python module under bakecli/, relative to it (__init__.py files included),
    but the map kinds' own modules (`KINDS_FOLDER`, whose pages document them)."""
    return sorted(m for m in (str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
                              if "__pycache__" not in p.parts)
                  if not m.startswith(KINDS_FOLDER) or m == KINDS_FOLDER + "__init__.py")


ROW = re.compile(r"^\|\s*`([^`]+\.py)`\s*\|", re.M)


def architecture_problems(text: str, present: list[str]) -> list[str]:
    section = text.split("## Every module", 1)
    if len(section) < 2:
        return ["docs/architecture.md: no '## Every module' section"]
    rows = set(ROW.findall(section[1]))
    return ([f"bakecli/{m} has no row in docs/architecture.md" for m in present
             if m not in rows]
            + [f"docs/architecture.md names bakecli/{m}, which does not exist"
               for m in sorted(rows - set(present))])


# ------------------------------------------------------------------------------------------
# the checks


def test_pages_exist() -> None:
    for name in COMMANDS:
        assert (DOCS / "commands" / f"{name}.md").is_file(), f"no page for `bakecli {name}`"
    for sub in ("index.md", "architecture.md", "pipelines.md", "speed.md",
                "maps/normal-tangent.md", "maps/normal-object.md", "maps/height.md"):
        assert (DOCS / sub).is_file(), sub


def kind_pages() -> set[Path]:
    """docs/maps/<name>.md of every map kind: `test_every_map_kind_has_a_page` checks
    them, so a new kind is its module, its test and its page, and no index to edit."""
    from bakecli.maps import KINDS

    return {(DOCS / "maps" / f"{name}.md").resolve() for name in KINDS}


def test_every_page_is_linked_from_the_index() -> None:
    index = read_page(DOCS / "index.md")
    linked = {(DOCS / t.partition("#")[0]).resolve() for t in LINK.findall(index.prose)}
    missing = [rel(p) for p in DOCS.rglob("*.md") if p.resolve() not in linked
               and p.name != "index.md" and p.resolve() not in kind_pages()]
    assert missing == [], f"docs/index.md does not link: {missing}"


def test_every_map_kind_has_a_page() -> None:
    """Each map kind (bakecli/maps/kinds/) has docs/maps/<name>.md, which names the
    kind's module, and every page there is a kind's."""
    from bakecli.maps import KINDS

    for name in KINDS:
        page = DOCS / "maps" / f"{name}.md"
        assert page.is_file(), f"map kind {name} has no page {rel(page)}"
        module = f"bakecli/maps/kinds/{name.replace('-', '_')}.py"
        assert (ROOT / module).is_file(), module
        assert module in page.read_text(), f"{rel(page)} does not name {module}"
    extra = {p.resolve() for p in (DOCS / "maps").glob("*.md")} - kind_pages()
    assert not extra, f"pages of no map kind: {sorted(map(rel, extra))}"


def test_documented_options_exist() -> None:
    problems = [p for page in pages() for p in option_problems(read_page(page))]
    assert problems == [], "\n".join(problems)


def test_examples_parse(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # an empty folder: no example path exists by accident
    count = 0
    problems = []
    for page in pages():
        parsed = read_page(page)
        count += sum(len(invocations(line)) for line in parsed.code)
        folder = tmp_path / "_".join(page.relative_to(ROOT).parts)
        folder.mkdir()
        monkeypatch.chdir(folder)
        problems += example_problems(parsed, folder)
    assert problems == [], "\n".join(problems)
    assert count >= 20, f"only {count} examples found: is the extraction broken?"


def test_every_module_is_in_the_architecture_page() -> None:
    problems = architecture_problems(ARCHITECTURE.read_text(), modules())
    assert problems == [], "\n".join(problems)


def test_links_and_images_resolve() -> None:
    problems = [p for page in pages() for p in link_problems(read_page(page))]
    assert problems == [], "\n".join(problems)


# ------------------------------------------------------------------------------------------
# negative controls: each check fails on a page that breaks it


def test_a_bogus_option_in_an_example_fails(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    page = read_page(DOCS / "pipelines.md", "    bakecli bake a.obj b.ply -o out \\\n"
                     "        --size 64 --no-such-option\n")
    assert len(option_problems(page)) == 1
    assert "NoSuchOption" in example_problems(page, tmp_path)[0]


@pytest.mark.parametrize("line, error", [
    ("bakecli bake a.obj b.ply -o out --hit sideways", "BadParameter"),
    ("bakecli bake a.obj -o out", "MissingParameter"),
    ("bakecli bake ... --samples 3", "BadParameter"),
    ("bakecli bkae a.obj b.ply -o out", "No such command"),
    ("bakecli --no-such-option bake a.obj b.ply -o out", "NoSuchOption"),
    ("bakecli bake a.obj b.ply -o out --config bake.toml", "InputError"),  # no such file
    ("bakecli batch jobs.toml -j", "BadOptionUsage"),
])
def test_bad_examples_fail(line: str, error: str, tmp_path: Path,
                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    problems = example_problems(read_page(DOCS / "x.md", f"    {line}\n"), tmp_path)
    assert len(problems) == 1 and error in problems[0], problems


def test_a_config_with_an_unknown_key_fails(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    text = ("```toml\n# bake.toml: settings\n[bake]\nsize = 64\nno-such-key = 1\n```\n\n"
            "    bakecli bake a.obj b.ply -o out --config bake.toml\n")
    problems = example_problems(read_page(DOCS / "x.md", text), tmp_path)
    assert len(problems) == 1 and "no-such-key" in problems[0], problems
    good = example_problems(read_page(DOCS / "x.md", text.replace("no-such-key = 1\n", "")),
                            tmp_path)
    assert good == []


def test_options_of_another_command_fail() -> None:
    # --strength is height2normal's and displace's, not bake's or check's
    assert option_problems(read_page(DOCS / "commands" / "bake.md", "Use `--strength 2`.\n"))
    assert option_problems(read_page(DOCS / "x.md", "    bakecli check a b --strength 2\n"))
    assert option_problems(read_page(DOCS / "x.md", "`bakecli check a b --strength 2`\n"))
    assert option_problems(read_page(DOCS / "x.md", "Use `--no-such-option`.\n"))
    assert option_problems(read_page(DOCS / "x.md", "    --no-such-option\n"))
    assert not option_problems(read_page(DOCS / "commands" / "bake.md",
                                         "    bakecli displace a b -o c --strength 2\n"))
    assert not option_problems(read_page(DOCS / "x.md",
                                         "`python bench/bench.py --no-such-option`\n"))


def test_a_module_without_a_row_fails() -> None:
    text = ARCHITECTURE.read_text()
    assert architecture_problems(text, [*modules(), "maps/new_kind.py"]) == [
        "bakecli/maps/new_kind.py has no row in docs/architecture.md"]
    assert architecture_problems(text + "| `gone.py` | removed |\n", modules()) == [
        "docs/architecture.md names bakecli/gone.py, which does not exist"]


def test_a_broken_link_fails() -> None:
    page = DOCS / "commands" / "x.md"
    assert link_problems(read_page(page, "![a](../no_such.png)\n"))
    assert link_problems(read_page(page, "[a](bake.md#no-such-heading)\n"))
    assert link_problems(read_page(page, "[a](#no-such-heading)\n"))
    assert not link_problems(read_page(page, "![a](../sheet_crate.png) [b](bake.md#options)"
                                             " [c](https://example.com/x.md)\n"))


def engine_table_problems(text: str) -> list[str]:
    """The engine table of docs/conventions/tangent-space.md against the presets --target
    sets (settings.TARGETS, TARGET_TANGENT_BASES)."""
    from bakecli.settings import TARGET_TANGENT_BASES, TARGETS

    problems = []
    seen = set()
    for row in re.findall(r"^\|(.*\(`--target (\w+)`\).*)\|$", text, re.M):
        cells = [c.strip() for c in row[0].split("|")]
        target = row[1]
        seen.add(target)
        if target not in TARGETS:
            problems.append(f"--target {target}: no such preset")
            continue
        y_down, bitangent = TARGETS[target]
        basis = TARGET_TANGENT_BASES.get(target, "mikktspace")
        if not cells[2].startswith("-Y" if y_down else "+Y"):
            problems.append(f"--target {target}: green {cells[2]!r}, the preset's y_down "
                            f"is {y_down}")
        if not cells[3].startswith(bitangent):
            problems.append(f"--target {target}: bitangent {cells[3]!r}, the preset's is "
                            f"{bitangent}")
        if ("mikktspace-blender" in cells[1]) != (basis == "mikktspace-blender"):
            problems.append(f"--target {target}: basis {cells[1]!r}, the preset's is {basis}")
    problems += [f"--target {t}: not in the engine table" for t in sorted(set(TARGETS) - seen)]
    return problems


def test_the_engine_table_is_what_target_sets() -> None:
    text = (DOCS / "conventions" / "tangent-space.md").read_text()
    assert engine_table_problems(text) == []
    wrong = text.replace("| Unreal (`--target unreal`) | MikkTSpace | -Y (DirectX)",
                         "| Unreal (`--target unreal`) | MikkTSpace | +Y (OpenGL)")
    assert wrong != text and engine_table_problems(wrong) == [
        "--target unreal: green '+Y (OpenGL)', the preset's y_down is True"]
