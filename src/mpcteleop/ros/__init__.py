"""ROS interoperability: a run as a bag with RosAria topics, replay of recorded robot bags
through the mapper and the assistance, and a live Foxglove view.

Everything here is a consumer: it reads a :class:`~mpcteleop.sim.trace.Trace` or a bag and
reuses the project's blocks. The heavy lifting (bag formats, CDR and ROS 1 serialisation,
message definitions, the Foxglove protocol) is done by ``rosbags``, ``mcap`` and
``foxglove-sdk`` (the ``ros`` extra).
"""
