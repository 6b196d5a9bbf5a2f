"""Shared test set-up: this folder is on sys.path, so tests import `box_room`.

A shell starts a background job (`make test &` in a script) with SIGINT ignored, and
children inherit that: the tools then keep ignoring Ctrl-C, as they should under
`nohup` (`rlslam.apps.cli.stop_requests`), and the tests that press Ctrl-C on a child
process would wait in vain. So the suite gives its children the terminal's default.
"""

import signal

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
