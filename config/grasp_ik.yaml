# Placeholder: the node engineer fills in the parameters.
grasp_ik_node:
  ros__parameters: {}
