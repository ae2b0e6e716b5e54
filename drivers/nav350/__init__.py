"""SICK NAV350 over TCP: CoLa-A/CoLa-B driver (``Nav350Source``) and a protocol-true fake."""
