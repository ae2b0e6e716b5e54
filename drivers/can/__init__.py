"""CAN driver: python-can frames decoded with cantools into the log contract's joints.

``section`` is the ``[can]`` model; ``config`` the DBC and its check; ``source.CanJointSource``
/ ``source.source_from_robot`` are the driver; ``fake``, ``socketcand`` and ``replay`` are the
fakes and recorded-log tools for tests and demos.
"""
