"""For the tests that interrupt a child process (a helper, not a test module)."""
import signal


def sigint_default():
    """``preexec_fn`` of a child to be interrupted: SIGINT handled as in a terminal's
    foreground job.  A shell that starts a job in the background without job control
    (``cmd &`` in a script, as a CI runner may) starts it with SIGINT ignored, and every
    process below inherits that: Ctrl-C is then not a test of anything."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
