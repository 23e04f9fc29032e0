# The scripted operator's strategy library: one tuned strategy per practiced heading
# (adroit_learner_node.demo.library describes the format). `adroit practice --out FILE`
# adds or replaces an entry; superseded strategies are deleted (git keeps them).
strategies:
- heading_deg: -81.0
  note: grasps with the wrist turned clockwise to its limit and turns the tube back toward x while lifting; the second of two searches over its cell, from the strategy found with --turn 0.69
  command: adroit practice --heading -81 --budget 300 --offsets -8 -4 0 4 8 --noise 0.01 --seeds 1 2 --seed 11
  floor:
    rate: 1.0
    offsets_deg: [0.0]
    seeds: [0]
    noise: 0.0
  parameters:
    wrist_dev: -0.524
    thumb_opp: 0.5260552941200606
    thumb_flex: 1.0354981196940731
    thumb_j1: -0.06172017974303069
    thumb_j0: -0.6687851509995437
    thumb_s: 2.60598700203749
    curl_mcp: 0.7262265645832134
    curl_pip: 1.571
    curl_start_s: 0.13338346842476326
    curl_s: 0.7871663343535182
    wrist_flex: 0.1775666236099782
    spread: 0.10738089969615336
    lift: -0.785
    lift_start_s: 2.930301266670205
    lift_s: 1.7382709587764982
    turn: 0.6990000000000001
    turn_start_s: 3.665283447831371
    turn_s: 0.7967534103723208
    lf_cup: 0.013631034600718045
- heading_deg: -63.0
  note: grasps with the wrist turned clockwise, turns it back while lifting and once more later (turn2), the fingers' curl tilted across the palm (gait_tilt), then rolls the held tube (roll); the search's 35th candidate
  command: adroit practice --heading -63 --budget 35 --offsets -9 -5 0 3 5 7 9 --noise 0.01 --seeds 5 6 7 --seed 31 --held --start <the -63 entry it replaced>
  floor:
    rate: 1.0
    offsets_deg: [0.0]
    seeds: [0]
    noise: 0.0
  parameters:
    wrist_dev: -0.27262631470515447
    thumb_opp: 0.8004725949943708
    thumb_flex: 1.2926046438917176
    thumb_j1: 0.47790225679290704
    thumb_j0: -0.22696868698930947
    thumb_s: 0.6111296565944474
    curl_mcp: 0.6218117921591928
    curl_pip: 1.2598813559926179
    curl_start_s: 2.996049320479184
    curl_s: 2.301038550789399
    wrist_flex: 0.4735565017184614
    spread: 0.1471819977164863
    lift: -0.785
    lift_start_s: 3.8150202103668316
    lift_s: 0.6862773418885176
    turn: 0.4434503154488498
    turn_start_s: 3.568929593592709
    turn_s: 1.431070406407291
    lf_cup: 0.05261205793736634
    turn2: 0.17423840447147815
    turn2_start_s: 4.860488557973909
    gait_tilt: 0.22061073261365466
    roll: 0.44378432684900215
    roll_s: 0.5226061925947397
- heading_deg: -45.0
  note: grasps with the wrist turned clockwise and turns the tube back while lifting, the little finger's metacarpal cupped
  command: adroit practice --heading -45 --budget 300 --offsets -8 -4 0 4 8 --noise 0.01 --seeds 1 2 --turn 0.45 --seed 7
  floor:
    rate: 0.9
    offsets_deg: [-8.0, -4.0, 0.0, 4.0, 8.0]
    seeds: [1, 2]
    noise: 0.01
  parameters:
    wrist_dev: -0.4232201492127391
    thumb_opp: 1.047
    thumb_flex: 1.242135416483149
    thumb_j1: 0.2272017497347831
    thumb_j0: -0.1453145139317704
    thumb_s: 1.2801365831089433
    curl_mcp: 1.4467875264226027
    curl_pip: 0.8353628831385803
    curl_start_s: 2.744733420293688
    curl_s: 1.1326180628765765
    wrist_flex: 0.23667056516061563
    spread: 0.05501173765113489
    lift: -0.785
    lift_start_s: 3.14083390371437
    lift_s: 0.5
    turn: 0.598220149212739
    turn_start_s: 3.832983585601317
    turn_s: 1.075384846125575
    lf_cup: 0.08555585000764637
- heading_deg: -27.0
  note: the wrist at its counter-clockwise limit (WRJ1 0.175), the thumb and the curl late
  command: adroit practice --heading -27 --budget 300 --offsets -8 -4 0 4 8 --noise 0.01 --seeds 1 2
  floor:
    rate: 0.9
    offsets_deg: [-8.0, -4.0, 0.0, 4.0, 8.0]
    seeds: [1, 2]
    noise: 0.01
  parameters:
    wrist_dev: 0.175
    thumb_opp: 0.9133613954691542
    thumb_flex: 1.309
    thumb_j1: 0.5159886463220318
    thumb_j0: -0.24336756451387023
    thumb_s: 1.2774223313197184
    curl_mcp: 0.7394350739164723
    curl_pip: 1.0671938204728157
    curl_start_s: 2.4781791051424933
    curl_s: 1.140697626281827
    wrist_flex: -0.03621098889896328
    spread: 0.219250483897656
    lift: -0.7657150351945832
    lift_start_s: 3.752210727435721
    lift_s: 0.8057877305405104
    turn_start_s: 3.8662178283331388
    turn_s: 1.0243597324361593
- heading_deg: -9.0
  note: searched on the open-loop replay of its demonstration
  command: adroit practice --heading -9 --budget 250 --offsets -6 0 6 --noise 0.01 --seeds 1 --replay
  floor:
    rate: 1.0
    offsets_deg: [0.0]
    seeds: [0]
    noise: 0.0
  parameters:
    wrist_dev: -0.015902473162373275
    thumb_opp: 0.8701733860970612
    thumb_flex: 1.309
    thumb_j1: 0.11620239246906933
    thumb_j0: -0.10242801713862601
    thumb_s: 1.196611942551431
    curl_mcp: 0.9822882281628212
    curl_pip: 1.571
    curl_start_s: 1.6054117882947034
    curl_s: 0.9764673509839435
    wrist_flex: 0.5220631140169315
    spread: 0.1383461632153279
    lift: -0.7845813820302274
    lift_start_s: 3.518703167300933
    lift_s: 0.8996230723544281
- heading_deg: 0.0
  note: 'FRONT, the Strategy defaults: the tube roughly square to the knuckles; thumb first, then a full curl (tuned by hand)'
  command: null
  floor:
    rate: 1.0
    offsets_deg: [0.0]
    seeds: [0]
    noise: 0.0
  parameters: {}
- heading_deg: 9.0
  note: searched on the open-loop replay of its demonstration
  command: adroit practice --heading 9 --budget 250 --offsets -6 0 6 --noise 0.01 --seeds 1 --replay
  floor:
    rate: 1.0
    offsets_deg: [0.0]
    seeds: [0]
    noise: 0.0
  parameters:
    wrist_dev: 0.175
    thumb_opp: 0.9039159684535161
    thumb_flex: 1.309
    thumb_j1: 0.524
    thumb_j0: -0.2942047724739979
    thumb_s: 1.7241438592888456
    curl_mcp: 0.7394350739164723
    curl_pip: 1.031862644010067
    curl_start_s: 2.500654717786331
    curl_s: 1.191618347176256
    wrist_flex: 0.057285397787934095
    spread: 0.2470346460342097
    lift: -0.785
    lift_start_s: 3.752210727435721
    lift_s: 0.8597228070688183
- heading_deg: 15.0
  note: 'TURNED: the tube turned counter-clockwise; the wrist turned toward it, thumb and curl later (tuned by hand)'
  command: null
  floor:
    rate: 1.0
    offsets_deg: [0.0]
    seeds: [0]
    noise: 0.0
  parameters:
    wrist_dev: 0.14
    thumb_opp: 0.79
    thumb_flex: 0.86
    thumb_j1: 0.18
    thumb_j0: -0.29
    thumb_s: 2.03
    curl_mcp: 0.93
    curl_pip: 0.99
    curl_start_s: 2.0
    curl_s: 0.84
    wrist_flex: -0.02
    spread: 0.08
- heading_deg: 27.0
  note: the wrist at its counter-clockwise limit (WRJ1 0.175), a small turn back while lifting
  command: adroit practice --heading 27 --budget 300 --offsets -8 -4 0 4 8 --noise 0.01 --seeds 1 2
  floor:
    rate: 0.9
    offsets_deg: [-8.0, -4.0, 0.0, 4.0, 8.0]
    seeds: [1, 2]
    noise: 0.01
  parameters:
    wrist_dev: 0.175
    thumb_opp: 0.2328480536373842
    thumb_flex: 1.309
    thumb_j1: 0.43204775498200443
    thumb_j0: -0.21971571315857905
    thumb_s: 1.3644241427723254
    curl_mcp: 0.6783494206748737
    curl_pip: 1.002726704941795
    curl_start_s: 1.0012767477666893
    curl_s: 0.866882331022625
    wrist_flex: 0.611
    spread: 0.2004431710445611
    lift: -0.7463699012928319
    lift_start_s: 3.3964157002914783
    lift_s: 1.0744389879314333
    turn: -0.05889636773747792
    turn_start_s: 4.065365390224746
    turn_s: 0.4565585165929792
    lf_cup: 0.002453114731114696
- heading_deg: 45.0
  note: the thumb under the palm, the little finger's metacarpal cupped, the wrist turned clockwise at 2.3 s, the fingers curled in a gait; its first turn refined by the cell search on study seed 3
  command: adroit practice --heading 45 --method cell --params turn2 turn2_start_s turn2_s turn turn_start_s turn_s regrasp_start_s regrasp_s lift lift_start_s wrist_dev wrist_flex thumb2_opp thumb2_flex open_mcp close_start_s curl_start_s thumb_s spread --no-confirm --workers 2
  floor:
    rate: 0.7
    offsets_deg: [-8.0, -4.0, 0.0, 4.0, 8.0]
    seeds: [1, 2]
    noise: 0.01
  parameters:
    wrist_dev: -0.10166616073480653
    thumb_opp: 1.0277123621927564
    thumb_flex: 1.100448716413267
    thumb_j1: 0.524
    thumb_j0: -0.5005242616824399
    thumb_s: 1.7371506626319744
    curl_mcp: 1.5020461190689944
    curl_pip: 1.571
    curl_start_s: 1.2335149915679486
    curl_s: 0.5281136854802604
    wrist_flex: -0.009315993195043927
    spread: 0.3
    lift: -0.09878436100727371
    lift_start_s: 4.0
    lift_s: 0.5
    turn: -0.2723338392651935
    turn_start_s: 2.313688672832907
    turn_s: 0.44999999999999996
    lf_cup: 0.46517616072549456
    regrasp_start_s: 5.87777676396946
    regrasp_s: 0.7913355339801909
    open_mcp: 0.28957757113839255
    open_pip: 0.8811130123447862
    thumb2_opp: -0.32460858413374905
    thumb2_flex: 1.2241582177538743
    close_s: 0.7364728062317691
    close_mcp: 1.3357178081921357
    close_pip: 1.2496675627704654
    turn2: -0.13774236238882923
    turn2_start_s: 4.308125787763237
    turn2_s: 0.2
    gait_tilt: -0.03311238625054914
    gait_stagger_s: 0.3223732855502319
- heading_deg: 63.0
  note: 'a regrasp: the first curl moves the tube, the fingers reopen and close again while the wrist turns twice (a ratchet), then the fingers roll the held tube toward x'
  command: adroit practice --heading 63 --method cell --params roll roll_start_s roll_s --workers 2 --start <the +63 entry it replaced, with roll -0.6 from 4.7 s>
  floor:
    rate: 0.5
    offsets_deg: [-8.0, -4.0, 0.0, 4.0, 8.0]
    seeds: [1, 2]
    noise: 0.01
  parameters:
    wrist_dev: -0.524
    thumb_opp: -0.6053706434725172
    thumb_flex: 0.6742405706716279
    thumb_j1: 0.223317987050873
    thumb_j0: -0.6366341615223182
    thumb_s: 0.4308413259352251
    curl_mcp: 0.8837181366514326
    curl_pip: 0.5424104895147516
    curl_start_s: 0.08737478886135867
    curl_s: 1.4261329477383309
    wrist_flex: 0.611
    spread: -0.294063579150813
    lift: -0.5536996795368413
    lift_start_s: 3.975863227284518
    lift_s: 0.713744492106404
    turn: 0.2768773835376349
    turn_start_s: 3.2943100619237975
    turn_s: 0.9524742091494013
    lf_cup: 0.0272191274809956
    regrasp_start_s: 2.936358559633712
    regrasp_s: 0.2
    open_mcp: 0.5410712253656759
    open_pip: 0.33636911084924737
    thumb2_opp: 1.047
    thumb2_flex: 0.3942598849719148
    close_start_s: 4.440551978133436
    close_s: 0.5286842038179009
    close_mcp: 1.0949689448798194
    close_pip: 0.6574865898339806
    turn2: -0.65
    turn2_start_s: 4.358745199407875
    turn2_s: 0.7649514176433584
    roll: -0.6
    roll_start_s: 4.55
- heading_deg: 81.0
  note: the wrist at its clockwise limit and turned back before the grasp, a regrasp that closes the fingers hard and in a gait, then the held tube rolled; searched at 85-89 deg
  command: adroit practice --heading 81 --budget 1500 --offsets 4 6 8 --noise 0.01 --seeds 1 --seed 23 --held --start <the first search's best, its close_mcp set to 1.2>
  floor:
    rate: 0.6
    offsets_deg: [-8.0, -4.0, 0.0, 4.0, 8.0]
    seeds: [1, 2]
    noise: 0.01
  parameters:
    wrist_dev: -0.49121149624945576
    thumb_opp: -0.5143847792077475
    thumb_flex: 1.309
    thumb_j1: 0.09813821850493372
    thumb_j0: -1.2403227043516192
    thumb_s: 0.3
    curl_mcp: 0.42340776667403257
    curl_pip: 0.5423627634857189
    curl_start_s: 0.05899012139934187
    curl_s: 0.964290111371581
    wrist_flex: 0.41234843078431044
    spread: -0.20719829055085143
    lift: -0.7373173887158713
    lift_start_s: 4.0
    lift_s: 0.5557965582642983
    turn: 0.4292846929860766
    turn_start_s: 2.0
    turn_s: 0.8751768611149239
    lf_cup: 0.11267056186255071
    regrasp_start_s: 1.1452505738427385
    regrasp_s: 1.2777388130982186
    open_mcp: 0.7513082718411856
    open_pip: 0.14394742737883165
    thumb2_opp: 0.02132367185931422
    thumb2_flex: 0.0
    close_start_s: 5.517999422767897
    close_s: 0.2
    close_mcp: 1.2
    close_pip: 0.5564812522615402
    turn2: -0.479123104945573
    turn2_start_s: 4.953404396921426
    turn2_s: 0.43047836071594525
    gait_tilt: -0.02280744791804512
    gait_stagger_s: 1.0
    roll: -0.5701020024978404
    roll_start_s: 4.38775942949988
    roll_s: 0.5292372697232093
