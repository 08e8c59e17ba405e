"""The trio daemon: the UDP sockets, the clock loops, the control socket, the case log file
and the status, around the sans-IO core (``docs/serve.md``, ``docs/control.md``)."""
