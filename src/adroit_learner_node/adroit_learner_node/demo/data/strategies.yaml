# The scripted operator's strategy library: one tuned strategy per practiced heading
# (adroit_learner_node.demo.library describes the format). `adroit practice --out FILE`
# adds or replaces an entry; superseded strategies are deleted (git keeps them).
strategies:
- heading_deg: -81.0
  note: grasps with the wrist turned clockwise to its limit, turns the tube back toward x while lifting and once more after, the little finger's metacarpal cupped
  command: adroit practice --heading -81 --budget 100 --offsets -8 -4 0 4 8 --noise 0.01 --seeds 1 2 --seed 11
  floor:
    rate: 0.8
    offsets_deg: [-8.0, -4.0, 0.0, 4.0, 8.0]
    seeds: [1, 2]
    noise: 0.01
  parameters:
    wrist_dev: -0.524
    thumb_opp: 0.11406735134478208
    thumb_flex: 1.1109655833118228
    thumb_j1: -0.002786125269687273
    thumb_j0: -0.6687851509995437
    thumb_s: 2.842587596016181
    curl_mcp: 0.838174793784128
    curl_pip: 1.571
    curl_start_s: 0.13338346842476326
    curl_s: 0.717086878298012
    wrist_flex: 0.23102024788388342
    spread: 0.13304634176749255
    lift: -0.785
    lift_start_s: 2.7886095428123974
    lift_s: 1.5597487162943924
    turn: 0.6990000000000001
    turn_start_s: 4.059393311541434
    turn_s: 0.9406066884585664
    lf_cup: 0.5553862901511127
    regrasp_s: 0.337978954589076
    open_mcp: 0.3132270074115277
    open_pip: 0.3154777332926948
    thumb2_opp: 1.047
    thumb2_flex: 1.309
    close_s: 0.8045849811193118
    close_pip: 1.4892324440420808
    turn2: 0.30614668930271227
    turn2_start_s: 4.782078919761158
    turn2_s: 0.2494663733612223
    gait_stagger_s: -0.02742474860866385
    roll: 0.03149451739340076
    roll_start_s: 4.847623020462848
    roll_s: 0.548589078355077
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
  note: the little finger's metacarpal cupped, the fingers curled in a gait, the wrist turned clockwise at 2.3 s and again at 3.9 s
  command: 'adroit practice --heading 45 --budget 400 --offsets -4 0 4 --noise 0.01 --seeds 1 --seed 47 --start <the best of: adroit practice --heading 45 --method cma --budget 25 --offsets -4 0 4 --noise 0.01 --seeds 1 --seed 46 --turn 0.45>'
  floor:
    rate: 0.3333333333333333
    offsets_deg: [-4.0, 0.0, 4.0]
    seeds: [1]
    noise: 0.01
  parameters:
    wrist_dev: 0.022888271148513578
    thumb_opp: 0.7890908620066805
    thumb_flex: 0.6674897402882835
    thumb_j1: 0.524
    thumb_j0: -0.7603810576163135
    thumb_s: 2.844552511255647
    curl_mcp: 1.571
    curl_pip: 0.8764137834036632
    curl_start_s: 0.6778866770437011
    curl_s: 0.7313047632675569
    wrist_flex: 0.2071601128169646
    spread: 0.16208966212082004
    lift: 0.1365887895831038
    lift_start_s: 3.2177411768521473
    lift_s: 1.0468643785015606
    turn: -0.4194067576107105
    turn_start_s: 2.2953685209753396
    turn_s: 0.35528774618740133
    lf_cup: 0.559205722496181
    regrasp_start_s: 5.9774485913873034
    regrasp_s: 0.6325164046588664
    open_mcp: 0.32323333032169854
    open_pip: 1.4166059599495504
    thumb2_opp: -0.9719581032864776
    thumb2_flex: 0.22495913730117562
    close_s: 0.7670499602472431
    close_mcp: 0.9580713082130109
    close_pip: 0.8743005190137945
    turn2: -0.6425789729398654
    turn2_start_s: 3.9081878538060697
    turn2_s: 1.2876318657054104
    gait_tilt: 0.10081401002495567
    gait_stagger_s: 1.0
    roll: -0.04075726095117034
    roll_start_s: 5.231600119949073
    roll_s: 0.5153021011543459
- heading_deg: 63.0
  note: a regrasp at 1.2 s while the wrist turns twice (a ratchet), then the fingers roll the held tube toward x
  command: 'adroit practice --heading 63 --budget 300 --offsets -4 0 4 --noise 0.01 --seeds 1 --seed 64 --held --start <the best of: adroit practice --heading 63 --budget 300 --offsets -4 0 4 --noise 0.01 --seeds 1 --seed 63 --held>'
  floor:
    rate: 0.6666666666666666
    offsets_deg: [-4.0, 0.0, 4.0]
    seeds: [1]
    noise: 0.01
  parameters:
    wrist_dev: -0.524
    thumb_opp: -0.8333216197458824
    thumb_flex: 1.3000193272565197
    thumb_j1: 0.19910578107763988
    thumb_j0: -1.2703535059898747
    thumb_s: 0.5368639907127374
    curl_mcp: 0.2299930154995078
    curl_pip: 0.45405031928066447
    curl_start_s: 0.0
    curl_s: 1.192716673221778
    wrist_flex: 0.611
    spread: -0.2985172905435456
    lift: -0.785
    lift_start_s: 4.0
    lift_s: 0.6429166157972972
    turn: 0.4197528240793397
    turn_start_s: 2.4478267322977842
    turn_s: 0.3
    lf_cup: 0.4590905040593304
    regrasp_start_s: 1.235812795733858
    regrasp_s: 1.2348108602723582
    open_mcp: 0.6010285443779666
    open_pip: 0.20104761482415928
    thumb2_opp: -0.23259083333665814
    thumb2_flex: 0.0
    close_s: 0.6010228175654957
    close_mcp: 1.3660814340405043
    close_pip: 0.4696193692222385
    turn2: -0.7
    turn2_start_s: 4.622408900521334
    turn2_s: 0.3823718896558041
    gait_tilt: 0.1742214244575979
    gait_stagger_s: 0.9502596512187177
    roll: -0.7839322175111916
    roll_start_s: 4.567473251686235
    roll_s: 0.8616096458776358
- heading_deg: 81.0
  note: the wrist at its clockwise limit and turned back before the grasp, a regrasp that closes the fingers hard and in a gait, then the held tube rolled; searched at 81-89 deg
  command: 'adroit practice --heading 81 --budget 300 --offsets 0 4 8 --noise 0.01 --seeds 1 --seed 25 --held --start <the best of: adroit practice --heading 81 --budget 250 --offsets 0 4 8 --noise 0.01 --seeds 1 --seed 24 --held --turn 0.69>'
  floor:
    rate: 0.3333333333333333
    offsets_deg: [0.0, 4.0, 8.0]
    seeds: [1]
    noise: 0.01
  parameters:
    wrist_dev: -0.5003468874975742
    thumb_opp: -0.39598965507486167
    thumb_flex: 1.293551610863115
    thumb_j1: 0.09813821850493372
    thumb_j0: -0.9892706691944064
    thumb_s: 0.6883300063728581
    curl_mcp: 0.7896126759649554
    curl_pip: 0.13909210828769097
    curl_start_s: 0.1942895344456781
    curl_s: 0.858936402781155
    wrist_flex: 0.31375703190993176
    spread: -0.19957321837755285
    lift: -0.5979938476429929
    lift_start_s: 4.0
    lift_s: 0.5
    turn: 0.4292846929860766
    turn_start_s: 2.175413737268331
    turn_s: 0.41006608439001857
    lf_cup: 0.11267056186255071
    regrasp_start_s: 1.5442068982566362
    regrasp_s: 1.5
    open_mcp: 0.7513082718411856
    open_pip: 0.033130529860951954
    thumb2_opp: 0.02132367185931422
    thumb2_flex: 0.1578699768596374
    close_start_s: 5.020833357620485
    close_s: 0.6572943852577587
    close_mcp: 1.3026816208317689
    close_pip: 0.5332372492214894
    turn2: -0.47349176182459934
    turn2_start_s: 4.525719713899577
    turn2_s: 0.35207505071812134
    gait_tilt: 0.31437222984974783
    gait_stagger_s: 0.7722184577306099
    roll: -0.43097223953800223
    roll_start_s: 4.32997881992688
    roll_s: 0.5292372697232093
