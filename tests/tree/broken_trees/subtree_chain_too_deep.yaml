# expect: 132:12: …/t62/t63/t64: the tree nests deeper than 64 nodes (Subtrees expanded)
trees:
  t0:
    root: {Subtree: {tree: t1}}
  t1:
    root: {Subtree: {tree: t2}}
  t2:
    root: {Subtree: {tree: t3}}
  t3:
    root: {Subtree: {tree: t4}}
  t4:
    root: {Subtree: {tree: t5}}
  t5:
    root: {Subtree: {tree: t6}}
  t6:
    root: {Subtree: {tree: t7}}
  t7:
    root: {Subtree: {tree: t8}}
  t8:
    root: {Subtree: {tree: t9}}
  t9:
    root: {Subtree: {tree: t10}}
  t10:
    root: {Subtree: {tree: t11}}
  t11:
    root: {Subtree: {tree: t12}}
  t12:
    root: {Subtree: {tree: t13}}
  t13:
    root: {Subtree: {tree: t14}}
  t14:
    root: {Subtree: {tree: t15}}
  t15:
    root: {Subtree: {tree: t16}}
  t16:
    root: {Subtree: {tree: t17}}
  t17:
    root: {Subtree: {tree: t18}}
  t18:
    root: {Subtree: {tree: t19}}
  t19:
    root: {Subtree: {tree: t20}}
  t20:
    root: {Subtree: {tree: t21}}
  t21:
    root: {Subtree: {tree: t22}}
  t22:
    root: {Subtree: {tree: t23}}
  t23:
    root: {Subtree: {tree: t24}}
  t24:
    root: {Subtree: {tree: t25}}
  t25:
    root: {Subtree: {tree: t26}}
  t26:
    root: {Subtree: {tree: t27}}
  t27:
    root: {Subtree: {tree: t28}}
  t28:
    root: {Subtree: {tree: t29}}
  t29:
    root: {Subtree: {tree: t30}}
  t30:
    root: {Subtree: {tree: t31}}
  t31:
    root: {Subtree: {tree: t32}}
  t32:
    root: {Subtree: {tree: t33}}
  t33:
    root: {Subtree: {tree: t34}}
  t34:
    root: {Subtree: {tree: t35}}
  t35:
    root: {Subtree: {tree: t36}}
  t36:
    root: {Subtree: {tree: t37}}
  t37:
    root: {Subtree: {tree: t38}}
  t38:
    root: {Subtree: {tree: t39}}
  t39:
    root: {Subtree: {tree: t40}}
  t40:
    root: {Subtree: {tree: t41}}
  t41:
    root: {Subtree: {tree: t42}}
  t42:
    root: {Subtree: {tree: t43}}
  t43:
    root: {Subtree: {tree: t44}}
  t44:
    root: {Subtree: {tree: t45}}
  t45:
    root: {Subtree: {tree: t46}}
  t46:
    root: {Subtree: {tree: t47}}
  t47:
    root: {Subtree: {tree: t48}}
  t48:
    root: {Subtree: {tree: t49}}
  t49:
    root: {Subtree: {tree: t50}}
  t50:
    root: {Subtree: {tree: t51}}
  t51:
    root: {Subtree: {tree: t52}}
  t52:
    root: {Subtree: {tree: t53}}
  t53:
    root: {Subtree: {tree: t54}}
  t54:
    root: {Subtree: {tree: t55}}
  t55:
    root: {Subtree: {tree: t56}}
  t56:
    root: {Subtree: {tree: t57}}
  t57:
    root: {Subtree: {tree: t58}}
  t58:
    root: {Subtree: {tree: t59}}
  t59:
    root: {Subtree: {tree: t60}}
  t60:
    root: {Subtree: {tree: t61}}
  t61:
    root: {Subtree: {tree: t62}}
  t62:
    root: {Subtree: {tree: t63}}
  t63:
    root: {Subtree: {tree: t64}}
  t64:
    root: {Subtree: {tree: t65}}
  t65:
    root: {Subtree: {tree: t66}}
  t66:
    root: {Subtree: {tree: t67}}
  t67:
    root: {Subtree: {tree: t68}}
  t68:
    root: {Subtree: {tree: t69}}
  t69:
    root: {Subtree: {tree: t70}}
  t70:
    root: Detect
