"""Design without running a loop: `observer_tuning` (error dynamics, poles,
Bode), `bounds` (Cramér–Rao bounds of omega_0 and d) and `identification`
(a user's model from a recording)."""
