"""ehs_controllers: the thesis's controllers as ROS-free classes, plus the controller node.

Algorithm modules import only ehs_core, numpy and the standard library; the node
(``controller_node``) converts messages, calls ``step()`` and publishes.
"""
