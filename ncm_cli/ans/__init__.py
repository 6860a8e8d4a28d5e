"""The paper's learned baselines ANS-DeCen and ANS-Cen: the global policy of Active Neural SLAM
(Chaplot et al., ICLR 2020) extended to several robots (NeuralCoMapping paper, section 5.2).

``model`` the CNN actor-critic, ``obs`` its input planes and the goal of its action,
``projection`` a regressed goal -> a reachable cell, ``planner`` the two planners, ``io`` model
files, ``policy`` what ``ncm train`` needs of them. docs/ans.md explains the choices.
"""
