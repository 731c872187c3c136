"""lgrhp_viewer: a viser viewer of lgrhp's receding-horizon plans, live from `lgrhp serve` or from an
episode record; Talos posed by whole-body IK (Pinocchio).

Modules: ``record`` (records and live cycles → a time-indexed reference motion), ``ik`` (Talos model
and whole-body IK), ``protocol`` (the WebSocket protocol, validated against the server's schema),
``scene`` (the viser scene and GUI), ``timebars`` (per-cycle time bars), ``export`` (static HTML,
terrain mesh, PNG snapshots through headless Chromium).
"""

__version__ = "0.1.0"
