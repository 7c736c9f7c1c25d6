# expect: 3:1 (document): a spec file must be a mapping of fields
# A task written as a list of fields instead of a mapping.
- name: grasping_case
- scene: {}
- stages: []
