/* Writes the bundled demo clip: a 17-joint humanoid (MotionBuilder-style
 * CMU joint names, centimetres, Y up, T-pose zero pose, ZXY rotation
 * channels) that stands, breathes, looks around and waves with its right
 * hand for six seconds at 60 frames per second. The project makes this clip
 * itself so that the quick start and the tests need no third-party data; it
 * is deliberately independent of libtendon (plain printf), so a bug in the BVH
 * writer cannot hide in the fixture that tests it.
 *
 * usage: tn_gen_clip OUT.bvh */
#include <math.h>
#include <stdio.h>

#define PI 3.14159265358979323846
#define FPS 60
#define SECONDS 6

typedef struct joint {
  const char *name;
  int depth;
  double off[3];
  int end; /* has an End Site with this offset in end_off */
  double end_off[3];
} joint;

/* Depth-first, parents before children; the depth gives the nesting. */
static const joint J[] = {
    {"Hips", 0, {0, 0, 0}, 0, {0}},
    {"Spine", 1, {0, 10, 0}, 0, {0}},
    {"Spine1", 2, {0, 20, 0}, 0, {0}},
    {"Neck", 3, {0, 22, 0}, 0, {0}},
    {"Head", 4, {0, 10, 0}, 1, {0, 18, 0}},
    {"LeftArm", 3, {18, 18, 0}, 0, {0}},
    {"LeftForeArm", 4, {28, 0, 0}, 0, {0}},
    {"LeftHand", 5, {25, 0, 0}, 1, {15, 0, 0}},
    {"RightArm", 3, {-18, 18, 0}, 0, {0}},
    {"RightForeArm", 4, {-28, 0, 0}, 0, {0}},
    {"RightHand", 5, {-25, 0, 0}, 1, {-15, 0, 0}},
    {"LeftUpLeg", 1, {9, -5, 0}, 0, {0}},
    {"LeftLeg", 2, {0, -42, 0}, 0, {0}},
    {"LeftFoot", 3, {0, -42, 0}, 1, {0, -6, 14}},
    {"RightUpLeg", 1, {-9, -5, 0}, 0, {0}},
    {"RightLeg", 2, {0, -42, 0}, 0, {0}},
    {"RightFoot", 3, {0, -42, 0}, 1, {0, -6, 14}},
};
#define NJ ((int)(sizeof J / sizeof J[0]))

static void indent(FILE *f, int d) {
  for (int i = 0; i < d; i++)
    fputc('\t', f);
}

/* Smooth 0 -> 1 ramp over [a, b] (cosine ease). */
static double ease(double t, double a, double b) {
  if (t <= a)
    return 0;
  if (t >= b)
    return 1;
  return 0.5 - 0.5 * cos(PI * (t - a) / (b - a));
}

int main(int argc, char **argv) {
  if (argc != 2) {
    fprintf(stderr, "usage: %s OUT.bvh\n", argv[0]);
    return 2;
  }
  FILE *f = fopen(argv[1], "w");
  if (!f) {
    perror(argv[1]);
    return 1;
  }
  fprintf(f, "HIERARCHY\n");
  for (int i = 0; i < NJ; i++) {
    int d = J[i].depth;
    indent(f, d);
    fprintf(f, "%s %s\n", i == 0 ? "ROOT" : "JOINT", J[i].name);
    indent(f, d);
    fprintf(f, "{\n");
    indent(f, d + 1);
    fprintf(f, "OFFSET %.2f %.2f %.2f\n", J[i].off[0], J[i].off[1], J[i].off[2]);
    indent(f, d + 1);
    if (i == 0)
      fprintf(f, "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
                 "Yrotation\n");
    else
      fprintf(f, "CHANNELS 3 Zrotation Xrotation Yrotation\n");
    if (J[i].end) {
      indent(f, d + 1);
      fprintf(f, "End Site\n");
      indent(f, d + 1);
      fprintf(f, "{\n");
      indent(f, d + 2);
      fprintf(f, "OFFSET %.2f %.2f %.2f\n", J[i].end_off[0], J[i].end_off[1],
              J[i].end_off[2]);
      indent(f, d + 1);
      fprintf(f, "}\n");
    }
    /* Close every joint whose subtree ends here. */
    int next = i + 1 < NJ ? J[i + 1].depth : 0;
    for (int k = d; k >= next; k--) {
      indent(f, k);
      fprintf(f, "}\n");
    }
  }
  int frames = FPS * SECONDS + 1;
  fprintf(f, "MOTION\nFrames: %d\nFrame Time: %.8f\n", frames, 1.0 / FPS);
  for (int fr = 0; fr < frames; fr++) {
    double t = (double)fr / FPS;
    double up = ease(t, 0.3, 1.3) - ease(t, 4.6, 5.6); /* right arm raised */
    double breathe = sin(2 * PI * 0.25 * t);
    double rot[NJ][3] = {{0}}; /* Z, X, Y degrees per joint */
    rot[1][1] = 2.0 * breathe;                  /* Spine leans a little */
    rot[2][1] = 1.5 * breathe;                  /* Spine1 */
    rot[3][2] = 25.0 * sin(2 * PI * 0.2 * t);   /* Neck pans */
    rot[4][1] = 10.0 * sin(2 * PI * 0.33 * t);  /* Head nods */
    rot[4][0] = 6.0 * sin(2 * PI * 0.15 * t);   /* Head rolls */
    rot[5][0] = -75.0;                          /* LeftArm down at the side */
    rot[6][1] = -10.0;
    rot[8][0] = 75.0 - 140.0 * up;              /* RightArm down, then up */
    rot[9][0] = up * 25.0 * sin(2 * PI * 1.2 * t); /* RightForeArm waves */
    rot[10][2] = up * 15.0 * sin(2 * PI * 1.2 * t + 0.5);
    rot[12][1] = 3.0;                           /* knees soft */
    rot[15][1] = 3.0;
    rot[0][2] = 5.0 * sin(2 * PI * 0.1 * t);    /* Hips turn slowly */
    double root[3] = {1.5 * sin(2 * PI * 0.1 * t), 95.0 + 0.4 * breathe, 0.0};
    fprintf(f, "%.4f %.4f %.4f", root[0], root[1], root[2]);
    for (int i = 0; i < NJ; i++)
      fprintf(f, " %.4f %.4f %.4f", rot[i][0], rot[i][1], rot[i][2]);
    fputc('\n', f);
  }
  if (fclose(f) != 0) {
    perror(argv[1]);
    return 1;
  }
  return 0;
}
