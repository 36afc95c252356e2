from sb3_dbc.dbc.dbc import DBCSAC

__all__ = ["DBCSAC"]
