# The CMU skeleton as the common BVH conversions of the CMU database name it (Hips, LHipJoint, LeftUpLeg, ...).
# Their unit is about 1/0.45 inch; scale ~0.0564 m. Y up, facing +z.
name: cmu_bvh
up: "+y"
forward: "+z"
unit_scale: 0.056444
joints:
  Pelvis: Hips
  L_Hip: LeftUpLeg
  L_Knee: LeftLeg
  L_Ankle: LeftFoot
  L_Toe: LeftToeBase
  L_Toe_end: LeftToeBase_end
  R_Hip: RightUpLeg
  R_Knee: RightLeg
  R_Ankle: RightFoot
  R_Toe: RightToeBase
  R_Toe_end: RightToeBase_end
  Torso: LowerBack
  Spine: Spine
  Chest: Spine1
  Neck: Neck
  Head: Neck1
  Head_end: Head
  L_Thorax: LeftShoulder
  L_Shoulder: LeftArm
  L_Elbow: LeftForeArm
  L_Wrist: LeftHand
  L_Hand: LeftFingerBase
  L_Hand_end: LeftHandIndex1
  R_Thorax: RightShoulder
  R_Shoulder: RightArm
  R_Elbow: RightForeArm
  R_Wrist: RightHand
  R_Hand: RightFingerBase
  R_Hand_end: RightHandIndex1
