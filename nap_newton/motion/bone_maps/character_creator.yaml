# Character-Creator rig (CC_Base_* bones), as in the CMU BVH exports of docs/data.md: centimetres. Its exports differ in
# their world up axis from file to file (Y up or Z up), so it is read off each file (head above the ankles).
name: character_creator
up: auto
forward: auto
unit_scale: 0.01
joints:
  Pelvis: CC_Base_Pelvis
  L_Hip: CC_Base_L_Thigh
  L_Knee: CC_Base_L_Calf
  L_Ankle: CC_Base_L_Foot
  L_Toe: CC_Base_L_ToeBase
  L_Toe_end: CC_Base_L_MidToe1_end
  R_Hip: CC_Base_R_Thigh
  R_Knee: CC_Base_R_Calf
  R_Ankle: CC_Base_R_Foot
  R_Toe: CC_Base_R_ToeBase
  R_Toe_end: CC_Base_R_MidToe1_end
  Torso: CC_Base_Waist
  Spine: CC_Base_Spine01
  Chest: CC_Base_Spine02
  Neck: CC_Base_NeckTwist01
  Head: CC_Base_Head
  L_Thorax: CC_Base_L_Clavicle
  L_Shoulder: CC_Base_L_Upperarm
  L_Elbow: CC_Base_L_Forearm
  L_Wrist: CC_Base_L_Hand
  L_Hand: CC_Base_L_Mid1
  L_Hand_end: CC_Base_L_Mid3_end
  R_Thorax: CC_Base_R_Clavicle
  R_Shoulder: CC_Base_R_Upperarm
  R_Elbow: CC_Base_R_Forearm
  R_Wrist: CC_Base_R_Hand
  R_Hand: CC_Base_R_Mid1
  R_Hand_end: CC_Base_R_Mid3_end
