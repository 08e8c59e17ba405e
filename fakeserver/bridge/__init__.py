"""The bridge: where the domain (``sequences``) meets the codec (``fakeserver.protocol``).

Scenes become see / sense_body / hear events for a client's version and back (``render``),
body commands become actions and back (``actions``), a still player's view is rendered with
the wire's quantisation (``view``), and traces become case bases (``trace``, ``importer``).
"""
