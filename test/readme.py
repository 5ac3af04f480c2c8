"""The commands the README shows, read from it, and run exactly as written.

``commands()`` lists every command line of the README's ``bash`` blocks (a
trailing ``# comment`` dropped, backslash continuations joined). ``run(command)``
first checks that ``command`` is one of them, character for character, then
runs it the way a user would: a fresh ``bash`` (no profile, no rc file) that
sources ``tools/env.sh`` and runs the line, in a folder of the test's own
whose ``config`` is the repository's, so what it writes stays in that folder.
A test that runs a README command through ``run`` can therefore not drift from
the README.
"""

import os
import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
README = REPO / 'README.md'


MANUAL = re.compile(r'<!-- readme: (not run by the tests[^>]*)-->\s*$')


def blocks(text=None):
    """(language, lines, why not run or None) of every fenced code block of the README.

    A block right after a ``<!-- readme: not run by the tests ... -->`` line is
    not run by the tests; the comment says why (and what runs instead).
    """
    text = README.read_text(encoding='utf-8') if text is None else text
    out = []
    for m in re.finditer(r'^```(\w*)\n(.*?)^```', text, re.S | re.M):
        before = text[:m.start()].rstrip('\n').rsplit('\n', 1)[-1]
        manual = MANUAL.search(before)
        out.append((m.group(1), m.group(2).splitlines(),
                    manual.group(1).strip() if manual else None))
    return out


def commands(text=None, manual=False):
    """The command lines of the README's bash blocks, in order.

    ``manual``: those of the blocks marked as not run by the tests, instead.
    """
    out = []
    for lang, lines, why in blocks(text):
        if lang != 'bash' or (why is not None) != manual:
            continue
        joined = []
        for line in lines:
            if joined and joined[-1].endswith('\\'):
                joined[-1] = joined[-1][:-1].rstrip() + ' ' + line.strip()
            else:
                joined.append(line.rstrip())
        for line in joined:
            line = re.sub(r'\s+#\s.*$', '', line).strip()
            if line and not line.startswith('#'):
                out.append(line)
    return out


def workdir(tmp_path):
    """A folder to run README commands in: ``config`` (and ``results``) as in the repo."""
    work = Path(tmp_path) / 'work'
    work.mkdir(exist_ok=True)
    for name in ('config', 'Makefile', 'tools'):
        link = work / name
        if not link.exists():
            link.symlink_to(REPO / name)
    return work


def run(command, cwd, env=None, timeout=600):
    """Run README ``command`` in a fresh bash in ``cwd``; the CompletedProcess."""
    if command not in commands():
        raise AssertionError(f'not a command of the README: {command!r}')
    script = f'source {REPO / "tools" / "env.sh"} && cd {cwd} && {command}'
    base = env if env is not None else os.environ
    # A fresh shell as a user's: only what a login gives, plus the test run's DDS isolation.
    keep = ('HOME', 'USER', 'LANG', 'TERM', 'TMPDIR', 'ROS_DOMAIN_ID',
            'ROS_AUTOMATIC_DISCOVERY_RANGE', 'AUV_RECONFIG_DOMAIN_ID')
    clean = {k: base[k] for k in keep if k in base}
    clean['PATH'] = '/usr/local/bin:/usr/bin:/bin'
    if 'ROS_DOMAIN_ID' in clean:
        clean.setdefault('AUV_RECONFIG_DOMAIN_ID', clean['ROS_DOMAIN_ID'])
    return subprocess.run(['bash', '--noprofile', '--norc', '-c', script], cwd=cwd, env=clean,
                          capture_output=True, text=True, timeout=timeout)
