"""Navigation policies behind one interface (``ovgjax.rollout.Policy``)."""

from ovgjax.nav.oracle import OracleInputs, OracleState, make_oracle_policy

__all__ = ["OracleInputs", "OracleState", "make_oracle_policy"]
