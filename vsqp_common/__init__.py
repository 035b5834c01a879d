"""Small helpers shared by ``companion``, ``sitl`` and ``training`` (and nothing else).

DESIGN.md forbids ``companion`` and ``sitl`` from importing each other; what both need
(the MAVLink 2 signing rules, crash-safe file writes) lives here, with no dependency on
either of them.
"""
