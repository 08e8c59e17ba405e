"""The sans-IO server core: the roster, the sessions (a state table), the feeds, and what a
cycle sends (``presentation``); plain calls that return everything they produced
(``servercore.ServerCore``). No sockets, no clock: the daemon is the shell around it.
"""
