"""Run a command in a session of its own that ends with its parent.

    python -m quad_ftc.graph.own_session COMMAND [ARGUMENT ...]

The launch file runs the recorder so. A terminal's Ctrl-C goes to its whole foreground
process group at once, and the recorder must stop after the nodes whose messages it records
(as ``quad-ftc fly`` stops it); in a session of its own, only the launch file's stop
sequence reaches it. The command is exec'd in place (same PID, so the launch's signals reach
it), and gets SIGTERM, a stop request for every quad_ftc node, if its parent dies, as the
nodes of ``quad-ftc fly`` do (``die_with_parent``).
"""

import os
import signal
import sys

_PR_SET_PDEATHSIG = 1
EXIT_CANNOT_RUN = 127   # what a shell returns for a command it cannot run


def die_with_parent():
    """In the child: get SIGTERM if the parent dies, so no node outlives it (Linux)."""
    try:
        import ctypes
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def main(argv=None):
    """Start a session, ask for SIGTERM when the parent dies, exec ``argv``."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        print('usage: python -m quad_ftc.graph.own_session COMMAND [ARGUMENT ...]',
              file=sys.stderr)
        return 2
    parent = os.getppid()
    try:
        os.setsid()
    except OSError:
        pass   # a process-group leader cannot: it runs on in its group, signalled with it
    die_with_parent()
    if os.getppid() != parent:   # the parent died before prctl: nothing would signal us
        return 0
    try:
        os.execvp(argv[0], argv)
    except OSError as exc:
        print(f'own_session: cannot run {argv[0]}: {exc.strerror}', file=sys.stderr)
        return EXIT_CANNOT_RUN


if __name__ == '__main__':
    sys.exit(main())
