"""
The live view, without ROS: what the Foxglove WebSocket server offers and how.

:mod:`~resonant_ctrl.live.topics` is the table of the graph's topics the view serves and the
display-rate decimation; :mod:`~resonant_ctrl.live.server` the server itself (foxglove-sdk),
its latched topics, its clock and its parameters, which it forwards to a
:class:`~resonant_ctrl.live.server.ParameterBackend` (the node's parameter clients). The node
:mod:`resonant_ctrl.nodes.live_view` wires them to the graph.
"""
